#!/usr/bin/python3
"""Draw the scaling of lever-fit (log-log CPU time against samples per channel) for the fit
and for diagnose, as a PNG for docs/performance.md.

Each record is made by lever-sim (closed form for the fit, the nonlinear simulation for
diagnose, noise 0.05 mrad, 250 ms), then the whole command is run REPEAT times and the
smallest CPU time (user + sys of the child, so process start is included) is kept.

usage: /usr/bin/python3 tools/scaling-plot.py BUILD_DIR OUT.png [FIT_SIZES] [DIAGNOSE_SIZES]
  sizes are comma-separated samples per channel, e.g. 25,50,100,250,1000
Needs Debian's matplotlib (/usr/bin/python3); prints the table it plots."""
import os
import resource
import subprocess
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

REPEAT = 3
TRUTH = ["--pitch0-mrad", "0.8722", "--yaw0-mrad", "0.1947", "--pitch-rate0-mrad-s", "-387",
         "--yaw-rate0-mrad-s", "128.5", "--alpha-y-mrad", "0.685", "--alpha-z-mrad", "3.214"]


def cpu_of(cmd):
    """Smallest user+sys CPU seconds of REPEAT runs of cmd (output discarded)."""
    best = float("inf")
    for _ in range(REPEAT):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        best = min(best, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
    return best


def record(build, folder, n, model, extra=()):
    path = os.path.join(folder, f"{model}-{n}-{len(extra)}.csv")
    dt = 250.0 / n
    subprocess.run([os.path.join(build, "lever-sim"), "--rocket", "gem8", *TRUTH, "--model", model,
                    "--dt-ms", repr(dt), "--t-end-ms", repr(dt * (n - 1)), "--noise-mrad", "0.05", *extra,
                    "-o", path], check=True)
    return path


def main():
    build, out = sys.argv[1], sys.argv[2]
    fit_sizes = [int(x) for x in (sys.argv[3] if len(sys.argv) > 3 else "25,50,100,250,1000,2500,10000").split(",")]
    diag_sizes = [int(x) for x in (sys.argv[4] if len(sys.argv) > 4 else "25,50,100,250,500,1000").split(",")]
    fit = os.path.join(build, "lever-fit")
    rows = {"fit": [], "diagnose, clean": [], "diagnose, spin drift 150 rad/s^2": []}
    with tempfile.TemporaryDirectory() as folder:
        for n in fit_sizes:
            rows["fit"].append((n, cpu_of([fit, record(build, folder, n, "closed-form"), "--json"])))
            print(f"fit {n}: {rows['fit'][-1][1] * 1e3:.1f} ms", flush=True)
        for n in diag_sizes:
            clean = record(build, folder, n, "nonlinear")
            drift = record(build, folder, n, "nonlinear", ["--spin-accel-rad-s2", "150"])
            rows["diagnose, clean"].append((n, cpu_of([fit, "diagnose", clean, "--rocket", "gem8"])))
            rows["diagnose, spin drift 150 rad/s^2"].append((n, cpu_of([fit, "diagnose", drift, "--rocket", "gem8"])))
            print(f"diagnose {n}: clean {rows['diagnose, clean'][-1][1] * 1e3:.1f} ms, drift "
                  f"{rows['diagnose, spin drift 150 rad/s^2'][-1][1] * 1e3:.1f} ms", flush=True)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for (label, pts), marker in zip(rows.items(), "osd"):
        ax.loglog([p[0] for p in pts], [p[1] * 1e3 for p in pts], marker=marker, label=label)
    # Slopes 1 and 2 through the largest fit, over two decades below it, to read the growth.
    n1, y1 = rows["fit"][-1][0], rows["fit"][-1][1] * 1e3
    ax.loglog([n1 / 100, n1], [y1 / 100, y1], "k:", lw=0.8, label="linear (slope 1)")
    ax.loglog([n1 / 10, n1], [y1 / 100, y1], "k--", lw=0.8, label="quadratic (slope 2)")
    ax.set_xlabel("samples per channel")
    ax.set_ylabel("CPU per command, ms (user + sys, process start included)")
    ax.set_title("lever-fit scaling, GEM 8, 250 ms record")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out)
    print("| what | " + " | ".join(f"{n}" for n in sorted({p[0] for r in rows.values() for p in r})) + " |")
    for label, pts in rows.items():
        d = dict(pts)
        print(f"| {label} | " + " | ".join(f"{d[n] * 1e3:.0f} ms" if n in d else "" for n in
                                           sorted({p[0] for r in rows.values() for p in r})) + " |")


main()
