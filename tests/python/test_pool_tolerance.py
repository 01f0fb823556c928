"""leverfit.pool and the rocket tolerances in Python (docs/pool.md, docs/tolerances.md). The
expected objects come from the lever-fit executable (the same pool.json must come out) and the
truth of simulated flights."""
import json
import math

import numpy as np
import pytest

import leverfit

GEM8 = "datasets/gem8/lever.csv"


def write_flight(path, arrays):
    lines = [f"# flight: {arrays['flight']}", "# rocket: gem8", "# t_eog_ms: 0.0", "time_ms,pitch_mrad,yaw_mrad"]
    for t, p, y in zip(arrays["time_ms"], arrays["pitch_mrad"], arrays["yaw_mrad"]):
        lines.append(f"{t:.6f},{p:.6f},{y:.6f}")
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def archive(tmp_path):
    rng = np.random.default_rng(5)
    folder = tmp_path / "archive"
    folder.mkdir()
    for i in range(8):
        rate, phase = rng.uniform(50, 500), rng.uniform(0, 2 * math.pi)
        arrays = leverfit.simulate("gem8", pitch_rate0_mrad_s=rate * math.cos(phase),
                                   yaw_rate0_mrad_s=rate * math.sin(phase), alpha_z_mrad=rng.uniform(-5, 5),
                                   t_end_ms=200, dt_ms=4, noise_mrad=0.1, seed=i + 1, flight=f"f{i}")
        write_flight(folder / f"f{i}.csv", arrays)
    return folder


def test_pool_is_the_cli_pool_json(archive, cli, tmp_path):
    status, _, err = cli("pool", archive, "--share", "joint_stiffness", "-o", tmp_path / "out")
    assert status == 0, err
    expected = json.loads((tmp_path / "out" / "pool.json").read_text())
    got = leverfit.pool([archive], share=["joint_stiffness"])
    assert json.dumps(got, sort_keys=False) == json.dumps(expected, sort_keys=False)
    # Simulated with the file's rocket: the pooled factor is 1 within 3 sigma.
    s = got["shared"]["joint_stiffness"]
    assert abs(s["value"] - 1.0) < 3 * s["sigma"]
    assert got["homogeneity"]["flights"] == []


def test_pool_errors_are_exceptions(archive):
    with pytest.raises(leverfit.ModelError, match="'stiffness' is not a rocket factor"):
        leverfit.pool([archive], share=["stiffness"])
    with pytest.raises(leverfit.FitError, match="as many flights as shared factors"):
        leverfit.pool([archive / "f0.csv"], share=["joint_stiffness", "joint_damping"])


def test_fit_carries_the_three_sigmas(root, tmp_path):
    toml = tmp_path / "gem8-tol.toml"
    toml.write_text((root / "datasets" / "gem8.toml").read_text() + "[tolerance]\njoint_stiffness = 0.05\n")
    rocket = leverfit.Rocket.from_toml(str(toml))
    assert rocket.tolerances == {"joint_stiffness": 0.05}
    f = leverfit.fit(root / GEM8, rocket=str(toml))
    u = f.rocket_uncertainty
    assert u["dominant"] == "joint_stiffness"
    r = u["rate_mrad_s"]
    assert r["sigma_data"] == pytest.approx(f.mallaunch["rate_mrad_s"]["sigma"], rel=1e-12)
    assert r["sigma_rocket"] > 0
    assert r["sigma_combined"] == pytest.approx(math.hypot(r["sigma_data"], r["sigma_rocket"]), rel=1e-12)
    assert u == f.as_dict()["rocket_uncertainty"]
    # Without tolerances the rocket adds nothing.
    plain = leverfit.fit(root / GEM8).rocket_uncertainty
    assert plain["rate_mrad_s"]["sigma_rocket"] == 0 and plain["dominant"] is None


def test_pool_loss_is_the_cli_loss(archive, cli, tmp_path):
    status, _, err = cli("pool", archive, "--share", "joint_stiffness", "--loss", "huber:0.3", "-o", tmp_path / "out")
    assert status == 0, err
    expected = json.loads((tmp_path / "out" / "pool.json").read_text())
    assert leverfit.pool([archive], share=["joint_stiffness"], loss="huber:0.3") == expected
    status, _, err = cli("pool", archive, "--share", "joint_stiffness", "--loss", "bogus", "-o", tmp_path / "o2")
    assert status == 2 and err.count("\n") == 1 and "--loss" in err


def test_pool_per_flight_is_the_cli_per_flight(archive, cli, tmp_path):
    status, _, err = cli("pool", archive, "--share", "joint_stiffness", "--per-flight", "sensor_bias", "-o",
                         tmp_path / "out")
    assert status == 0, err
    expected = json.loads((tmp_path / "out" / "pool.json").read_text())
    got = leverfit.pool([archive], share=["joint_stiffness"], per_flight=["sensor_bias"])
    assert got == expected
    assert got["per_flight"] == ["sensor_bias"]
    assert leverfit.pool([archive], share=["joint_stiffness"])["per_flight"] == []
    with pytest.raises(leverfit.ModelError, match="per_flight: 'bias' is not a catalog effect"):
        leverfit.pool([archive], share=["joint_stiffness"], per_flight=["bias"])
    with pytest.raises(leverfit.ModelError, match="only effects linear in their parameters"):
        leverfit.pool([archive], share=["joint_stiffness"], per_flight=["spin_rate_drift"])


def test_pool_large_motion_is_the_cli_large_motion(archive, cli, tmp_path):
    status, _, err = cli("pool", archive, "--share", "joint_stiffness", "--large-motion", "on", "-o", tmp_path / "out")
    assert status == 0, err
    expected = json.loads((tmp_path / "out" / "pool.json").read_text())
    got = leverfit.pool([archive], share=["joint_stiffness"], large_motion="on")
    assert got == expected
    assert got["large_motion"]["applied"] is True and got["large_motion"]["mode"] == "on"
    off = leverfit.pool([archive], share=["joint_stiffness"], large_motion="off")
    assert off["large_motion"]["applied"] is False and off["large_motion"]["flights_checked"] == 0
    with pytest.raises(leverfit.ModelError, match="large_motion: 'maybe' is not one of auto, on, off"):
        leverfit.pool([archive], share=["joint_stiffness"], large_motion="maybe")
