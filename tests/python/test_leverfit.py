"""Claims about the leverfit Python module (issue 9 item 4). Expected values come from the
lever-fit executable (the same report must come out), from numpy's own reading of the CSV,
from the seed paper's GEM 8 estimates and from the truth of simulated flights."""
import json
import math
import pathlib

import numpy as np
import pytest

import leverfit

GEM8 = "datasets/gem8/lever.csv"
PAPER_GEM8_MRAD = np.array([0.8722, 0.1947, -387.0, 128.5, 0.685, 3.214])  # seed paper, lsq


def assert_same_json(a, b, path="$"):
    """Equal structure; numbers equal to 1e-12 (relative to max(1, |b|))."""
    if isinstance(b, dict):
        assert isinstance(a, dict) and list(a) == list(b), path
        for k in b:
            assert_same_json(a[k], b[k], f"{path}.{k}")
    elif isinstance(b, list):
        assert isinstance(a, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_json(x, y, f"{path}[{i}]")
    elif isinstance(b, float) or (isinstance(b, int) and not isinstance(b, bool) and isinstance(a, float)):
        assert abs(a - b) <= 1e-12 * max(1.0, abs(b)), f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def read_csv_with_numpy(path):
    """The file's columns, read here (independently of the library): empty cells are NaN."""
    lines = [ln for ln in pathlib.Path(path).read_text().splitlines() if ln and not ln.startswith("#")]
    header = lines[0].split(",")
    rows = [[float(c) if c else math.nan for c in ln.split(",")] for ln in lines[1:]]
    return {name: np.array([r[i] for r in rows]) for i, name in enumerate(header)}


@pytest.mark.parametrize("method", ["least-squares", "both"])
def test_as_dict_is_the_cli_json(root, cli, method):
    status, out, err = cli(root / GEM8, "--json", "--method", method)
    assert status == 0, err
    f = leverfit.fit(str(root / GEM8), method=method)
    assert_same_json(f.as_dict(), json.loads(out))
    assert f.to_json() == out  # the very bytes


def test_table_is_the_cli_table(root, cli):
    status, out, _ = cli(root / GEM8)
    assert status == 0
    assert leverfit.fit(root / GEM8).table() == out


def test_gem8_estimates_agree_with_the_paper(root):
    f = leverfit.fit(root / GEM8)
    assert len(leverfit.Fit.names) == 6 and list(leverfit.Fit.names)[4:] == ["alpha_y", "alpha_z"]
    # The dataset is the paper's least-squares truth resampled with noise: within 3 sigma.
    assert np.all(np.abs(f.estimates - PAPER_GEM8_MRAD) < 3.0 * f.sigmas)


def test_sigmas_and_covariance_are_consistent(root):
    f = leverfit.fit(root / GEM8)
    c = f.covariance
    assert c.shape == (6, 6)
    assert np.allclose(c, c.T, rtol=0, atol=1e-12 * np.abs(c).max())
    assert np.all(np.linalg.eigvalsh(c) > -1e-9 * np.abs(c).max())
    assert np.allclose(f.sigmas, np.sqrt(np.diag(c)), rtol=1e-14, atol=0)


def test_residuals_are_data_minus_model(root):
    f = leverfit.fit(root / GEM8)
    for ch, idx in (("pitch", 0), ("yaw", 1)):
        d = f.__getattribute__(ch)
        model = f.model_curves(d["time_ms"])[idx]
        assert np.allclose(d["model_mrad"], model, rtol=0, atol=1e-9)
        assert np.allclose(d["residual_mrad"], d["value_mrad"] - d["model_mrad"], rtol=0, atol=1e-12)


def test_arrays_in_equals_file_in(root):
    by_file = leverfit.fit(root / GEM8)
    cols = read_csv_with_numpy(root / GEM8)
    rocket = leverfit.Rocket.from_toml(root / "datasets/gem8.toml")
    for arrays in (cols, {"time_s": cols["time_ms"] / 1000.0, "pitch_mrad": cols["pitch_mrad"], "yaw_mrad": cols["yaw_mrad"]}):
        by_arrays = leverfit.fit(arrays, rocket=rocket)
        # time_s -> ms is one multiplication, as in the CSV loader: same bits for time_ms.
        tol = 0 if "time_ms" in arrays else 1e-12
        assert np.allclose(by_arrays.estimates, by_file.estimates, rtol=tol, atol=0)
        assert np.allclose(by_arrays.covariance, by_file.covariance, rtol=max(tol, 1e-12), atol=0)
        for ch in ("pitch", "yaw"):
            assert np.allclose(getattr(by_arrays, ch)["residual_mrad"], getattr(by_file, ch)["residual_mrad"], rtol=0, atol=1e-12)
        assert by_arrays.warnings == by_file.warnings


def test_rocket_preset_and_file_are_the_same_rocket(root):
    preset = leverfit.Rocket.preset("gem8")
    from_file = leverfit.Rocket.from_toml(root / "datasets/gem8.toml")
    assert preset.c_factor == pytest.approx(from_file.c_factor, rel=1e-12)
    assert preset.spin_rate_rad_s == from_file.spin_rate_rad_s
    assert "gem7" in leverfit.Rocket.presets() and "gem8" in leverfit.Rocket.presets()
    with pytest.raises(leverfit.InputError, match="gem7, gem8"):
        leverfit.Rocket.preset("gem9")


def test_simulated_truth_is_recovered():
    truth = dict(pitch0_mrad=1.0, yaw0_mrad=-0.5, pitch_rate0_mrad_s=-300.0, yaw_rate0_mrad_s=120.0,
                 alpha_y_mrad=0.7, alpha_z_mrad=3.0)
    exact = leverfit.simulate("gem8", **truth, t_end_ms=200, dt_ms=2)
    f = leverfit.fit(exact, rocket="gem8", pitch_noise_mrad=0.01, yaw_noise_mrad=0.01)
    expected = np.array(list(truth.values()))
    # Noise-free samples written with 6 decimals: the truth to the rounding (1e-6 mrad).
    assert np.allclose(f.estimates, expected, rtol=0, atol=1e-4 * np.abs(expected).max())
    noisy = leverfit.simulate("gem8", **truth, t_end_ms=200, dt_ms=2, noise_mrad=0.05, seed=7)
    g = leverfit.fit(noisy)  # the simulated record names its rocket
    assert np.all(np.abs(g.estimates - expected) < 4.0 * g.sigmas)
    assert g.mallaunch["c_factor"] == pytest.approx(leverfit.Rocket.preset("gem8").c_factor, rel=1e-12)


def test_simulate_is_lever_sim(root, build, tmp_path):
    import subprocess
    out = tmp_path / "sim.csv"
    subprocess.run([str(build / "lever-sim"), "--rocket", "gem8", "--pitch0-mrad", "1", "--yaw-rate0-mrad-s", "50",
                    "--alpha-z-mrad", "2", "--t-end-ms", "100", "--dt-ms", "5", "--noise-mrad", "0.1", "--seed", "3",
                    "-o", str(out)], check=True)
    cols = read_csv_with_numpy(out)
    sim = leverfit.simulate("gem8", pitch0_mrad=1, yaw_rate0_mrad_s=50, alpha_z_mrad=2, t_end_ms=100, dt_ms=5,
                            noise_mrad=0.1, seed=3)
    for k in ("time_ms", "pitch_mrad", "yaw_mrad"):
        assert np.allclose(sim[k], cols[k], rtol=0, atol=5e-7)  # the file keeps 6 decimals


def test_diagnose_as_dict_is_the_cli_json(root, cli):
    status, out, err = cli("diagnose", root / GEM8, "--json")
    assert status == 0, err
    d = leverfit.diagnose(str(root / GEM8))
    assert_same_json(d.as_dict(), json.loads(out))
    assert isinstance(d.effects_found, list)


def test_diagnose_with_the_noise_given_is_the_cli_json(root, cli):
    # The known noise adds the chi-square check to the verdict (docs/diagnose.md §V): the same
    # checks must come out of both front ends, which both call diagnose_flight.
    status, out, err = cli("diagnose", root / GEM8, "--json", "--noise-mrad", "0.05")
    assert status == 0, err
    cli_json = json.loads(out)
    d = leverfit.diagnose(str(root / GEM8), noise_mrad=0.05)
    assert_same_json(d.as_dict(), cli_json)
    assert d.as_dict() != leverfit.diagnose(str(root / GEM8)).as_dict()
    with pytest.raises(ValueError):
        leverfit.diagnose(str(root / GEM8), noise_mrad=-1.0)
