#!/usr/bin/env python3
"""Fit the GEM 8 optical-lever record with leverfit and plot data, model and residuals.

    PYTHONPATH=build/python /usr/bin/python3 examples/fit_gem8.py [OUT.png]

Writes OUT.png (default gem8-fit.png) and prints the estimates with their 1-sigma and the
mallaunch rate. tests/python/test_examples.py runs it, so it cannot rot.
"""
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import leverfit  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main(out_png):
    fit = leverfit.fit(ROOT / "datasets/gem8/lever.csv")
    for name, unit, value, sigma in zip(fit.names, fit.units, fit.estimates, fit.sigmas):
        print(f"{name:>10} = {value:10.4f} +- {sigma:.4f} {unit}")
    m = fit.mallaunch
    print(f"mallaunch |omega'| = {m['rate_mrad_s']['value']:.2f} +- {m['rate_mrad_s']['sigma']:.2f} mrad/s")
    for w in fit.warnings:
        print("warning:", w)

    # The model as a smooth curve over the record, the data and residuals at the samples
    # (model_curves takes the file's clock in ms, the clock of fit.pitch["time_ms"]).
    t_end_ms = max(fit.pitch["time_ms"].max(initial=0.0), fit.yaw["time_ms"].max(initial=0.0))
    time_ms = np.linspace(0.0, t_end_ms, 500)
    pitch_model, yaw_model = fit.model_curves(time_ms)
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6), height_ratios=[3, 1])
    for ch, model, colour in (("pitch", pitch_model, "tab:blue"), ("yaw", yaw_model, "tab:red")):
        d = getattr(fit, ch)
        top.plot(d["time_ms"], d["value_mrad"], "o", color=colour, label=f"{ch} data")
        top.plot(time_ms, model, "-", color=colour, label=f"{ch} model")
        bottom.plot(d["time_ms"], d["residual_mrad"], "o-", color=colour, label=ch)
    top.set_ylabel("nose angle [mrad]")
    top.set_title("GEM 8: optical-lever data and the two-body least-squares fit")
    top.legend(ncol=2, fontsize="small")
    bottom.axhline(0.0, color="black", linewidth=0.5)
    bottom.set_xlabel("time after EOG [ms]")
    bottom.set_ylabel("residual [mrad]")
    fig.tight_layout()
    fig.savefig(out_png, dpi=100)
    print("wrote", out_png)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "gem8-fit.png")
