"""leverfit in a notebook: the headline in repr(), the report's HTML fragment in
_repr_html_(), a typed Diagnosis whose attributes carry docstrings, __version__, dict keys equal
to the JSON's and array-taking functions in the unit their arrays carry (ms). Expected values
come from the lever-fit executable (its --html page and --json), the CMakeLists project line
and numpy."""
import inspect
import json
import re

import numpy as np
import pytest

import leverfit
from conftest import ROOT

GEM8 = "datasets/gem8/lever.csv"


def properties(cls):
    """The properties a class defines itself (static ones included), by name."""
    return {k: v for k, v in vars(cls).items() if isinstance(v, property) or type(v).__name__ == "property"}


def test_version_is_the_project_version():
    text = (ROOT / "CMakeLists.txt").read_text()
    assert leverfit.__version__ == re.search(r"project\(lever_fit VERSION ([0-9.]+)", text).group(1)


def test_repr_of_a_fit_holds_the_headline(root):
    f = leverfit.fit(root / GEM8)
    m = f.as_dict()["mallaunch"]
    r = repr(f)
    assert r.startswith("<leverfit.Fit GEM 8 ")
    assert str(root / GEM8) in r
    # The table's rounding of the rate, its sigma and the total.
    assert f"|omega'| = {m['rate_mrad_s']['value']:.1f} +- {m['rate_mrad_s']['sigma']:.1f} mrad/s" in r
    assert f"total {m['total_rate_mrad_s']['value']:.1f} +- {m['total_rate_mrad_s']['sigma']:.1f}" in r


def test_repr_html_is_the_fragment_of_the_cli_page(root, cli, tmp_path):
    page = tmp_path / "fit.html"
    status, _, err = cli(root / GEM8, "--html", page)
    assert status == 0, err
    html = leverfit.fit(str(root / GEM8))._repr_html_()
    text = page.read_text()
    assert html.startswith("<h1>lever-fit report: ") and "<html" not in html and "<style>" not in html
    assert html in text  # the page is the fragment with a document around it
    assert 'data-json="mallaunch.rate_mrad_s.value"' in html and "<svg" in html


def test_diagnosis_is_typed_with_docstrings(root, cli):
    d = leverfit.diagnose(str(root / GEM8))
    status, out, err = cli("diagnose", root / GEM8, "--json")
    assert status == 0, err
    j = json.loads(out)
    assert d.verdict == j["verdict"]
    assert d.effects == j["effects_found"] and d.alternatives == j["alternatives"]
    h = d.headline
    assert isinstance(h, leverfit.Headline)
    assert h.value == pytest.approx(j["mallaunch"]["total_rate_mrad_s"]["value"], rel=1e-12)
    assert h.sigma == pytest.approx(j["mallaunch"]["total_rate_mrad_s"]["sigma"], rel=1e-12)
    assert h.determined == j["mallaunch"]["determined"]
    assert [m.effects for m in h.models] == [m["effects"] for m in j["mallaunch"]["models"]]
    assert np.allclose(h.weights, [m["weight"] for m in j["mallaunch"]["models"]], rtol=1e-12, atol=0)
    assert h.weights.sum() == pytest.approx(1.0, abs=1e-12)
    for cls in (leverfit.Diagnosis, leverfit.Headline, leverfit.CredibleModel, leverfit.Fit, leverfit.Rocket):
        props = properties(cls)
        assert props, cls
        for name, p in props.items():
            assert inspect.getdoc(p), f"{cls.__name__}.{name} has no docstring"
    for name in ("verdict", "effects", "alternatives", "headline", "residuals_before", "residuals_after"):
        assert name in properties(leverfit.Diagnosis)
    r = repr(d)
    assert r.startswith("<leverfit.Diagnosis GEM 8 ") and d.verdict in r
    assert f"{h.value:.2f} +- {h.sigma:.2f} mrad/s" in r


def test_diagnosis_residuals_are_numpy_arrays_in_ms(root):
    d = leverfit.diagnose(str(root / GEM8))
    f = leverfit.fit(str(root / GEM8))
    for ch in ("pitch", "yaw"):
        before, after = d.residuals_before[ch], d.residuals_after[ch]
        assert isinstance(before["residual_mrad"], np.ndarray) and isinstance(before["time_ms"], np.ndarray)
        assert before["time_ms"].shape == before["residual_mrad"].shape
        assert after["time_ms"].shape == after["residual_mrad"].shape
        # The base model's samples are the fit's, on the same (file) clock in ms.
        assert np.array_equal(before["time_ms"], getattr(f, ch)["time_ms"])
    # Nothing named on the shipped record: the final model is the base one.
    if not d.effects:
        for ch in ("pitch", "yaw"):
            assert np.array_equal(d.residuals_before[ch]["residual_mrad"], d.residuals_after[ch]["residual_mrad"])


def test_diagnosis_repr_html_is_the_fragment_of_the_cli_page(root, cli, tmp_path):
    page = tmp_path / "d.html"
    status, _, err = cli("diagnose", root / GEM8, "--html", page)
    assert status == 0, err
    html = leverfit.diagnose(str(root / GEM8))._repr_html_()
    assert html.startswith("<h1>lever-fit diagnose: ") and "<html" not in html
    assert html in page.read_text()


def test_mallaunch_keys_are_the_json_keys(root):
    f = leverfit.fit(root / GEM8, method="both")
    j = json.loads(f.to_json())
    assert f.mallaunch == j["mallaunch"]
    assert list(f.mallaunch) == list(j["mallaunch"])
    assert f.as_dict()["mallaunch"] == f.mallaunch


def test_model_curves_take_ms_on_the_file_clock(root):
    f = leverfit.fit(root / GEM8)
    for ch, idx in (("pitch", 0), ("yaw", 1)):
        d = getattr(f, ch)
        assert np.allclose(f.model_curves(d["time_ms"])[idx], d["model_mrad"], rtol=0, atol=1e-9)
    # A bare list is taken as ms too: [0, 100, 200] ms, not seconds.
    t = np.array([0.0, 100.0, 200.0])
    p, _ = f.model_curves([0, 100, 200])
    nearest = [np.argmin(np.abs(f.pitch["time_ms"] - x)) for x in t]
    assert np.all(np.abs(p) < 50.0)  # the record's angles are tens of mrad; 200 s would not be
    assert p[2] == pytest.approx(f.pitch["model_mrad"][nearest[2]], abs=3.0)
    with pytest.raises(TypeError):
        f.model_curves(t_s=[0.0, 0.1])  # the old keyword is gone
    with pytest.raises(ValueError):
        f.model_curves([[0.0, 1.0]])


def test_validation_is_the_cli_json(root, cli):
    status, out, err = cli(root / GEM8, "--json", "--validate-after-ms", "150")
    assert status == 0, err
    f = leverfit.fit(str(root / GEM8), validate_after_ms=150.0)
    assert f.validation == json.loads(out)["validation"]
    assert set(f.validation) == {"after_ms", "n", "rms_mrad", "noise_mrad", "ratio", "expected_ratio"}
    assert leverfit.fit(str(root / GEM8)).validation is None
    with pytest.raises(ValueError, match="validate_after_ms"):
        leverfit.fit(str(root / GEM8), validate_after_ms=-1.0)
    with pytest.raises(leverfit.ModelError, match="no sample at or after it"):
        leverfit.fit(str(root / GEM8), validate_after_ms=1e6)
