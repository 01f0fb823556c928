"""The data-quality checks through the Python module (docs/quality.md): a record in degrees under
its _mrad names warns in Fit.warnings and Diagnosis.warnings, and `data_quality` is the JSON's."""
import math

import numpy as np

import leverfit


def degrees_record():
    sim = leverfit.simulate("gem8", pitch0_mrad=1.0, pitch_rate0_mrad_s=-300.0, yaw_rate0_mrad_s=120.0,
                            alpha_z_mrad=3.0, t_end_ms=200, dt_ms=2, noise_mrad=0.05, seed=11)
    to_deg = 180.0 / math.pi / 1000.0
    return {"time_ms": np.asarray(sim["time_ms"]), "pitch_mrad": np.asarray(sim["pitch_mrad"]) * to_deg,
            "yaw_mrad": np.asarray(sim["yaw_mrad"]) * to_deg}


def test_degrees_under_mrad_warn_in_fit_and_diagnosis():
    f = leverfit.fit(degrees_record(), rocket="gem8")
    assert any("degrees" in w for w in f.warnings)
    kinds = [q["kind"] for q in f.data_quality]
    assert "noise_level" in kinds
    assert f.data_quality == f.as_dict()["data_quality"]
    d = leverfit.diagnose(degrees_record(), rocket="gem8")
    assert any("degrees" in w for w in d.warnings)
    assert d.data_quality == d.as_dict()["data_quality"]


def test_a_clean_record_has_no_finding():
    sim = leverfit.simulate("gem8", pitch0_mrad=1.0, pitch_rate0_mrad_s=-300.0, yaw_rate0_mrad_s=120.0,
                            alpha_z_mrad=3.0, t_end_ms=200, dt_ms=2, noise_mrad=0.05, seed=12)
    assert leverfit.fit(sim, rocket="gem8").data_quality == []
