"""The goal decision reads the same from Python as from the executable's JSON, table and batch
summary (docs/goal.md): Fit.goal and Diagnosis.goal are the JSON's mallaunch.goal, and the
--goal-mrad-s / goal_mrad_s argument moves the decision the same way in both."""
import csv
import json

import pytest

import leverfit

GEM8 = "datasets/gem8/lever.csv"


@pytest.mark.parametrize("goal", [None, 110.0, 200.0])
def test_fit_goal_is_the_cli_json_goal(root, cli, goal):
    args = ["--json"] + (["--goal-mrad-s", str(goal)] if goal else [])
    status, out, err = cli(root / GEM8, *args)
    assert status == 0, err
    want = json.loads(out)["mallaunch"]["goal"]
    f = leverfit.fit(str(root / GEM8), goal_mrad_s=goal)
    assert f.goal == want
    assert f.mallaunch["goal"] == want
    assert f.as_dict()["mallaunch"]["goal"] == want
    assert want["mrad_s"] == (goal or 10.0)
    # The table prints the same decision and probability.
    table = f.table()
    word = {"meets": "meets", "exceeds": "EXCEEDS", "undecided": "undecided"}[want["decision"]]
    assert f"goal: {word}" in table
    assert f"= {want['p_exceeds']:.3f} " in table


def test_the_decision_follows_the_goal(root):
    # GEM 8's shipped record reads about 112 +- 3 mrad/s: far above 10, near 110, far below 200.
    assert leverfit.fit(str(root / GEM8)).goal["decision"] == "exceeds"
    assert leverfit.fit(str(root / GEM8), goal_mrad_s=112.0).goal["decision"] == "undecided"
    assert leverfit.fit(str(root / GEM8), goal_mrad_s=200.0).goal["decision"] == "meets"
    low, high = leverfit.fit(str(root / GEM8)).goal["total_rate_interval_mrad_s"]
    assert 0.0 <= low < high


def test_diagnosis_goal_is_the_cli_json_goal(root, cli):
    status, out, err = cli("diagnose", root / GEM8, "--json", "--goal-mrad-s", "112")
    assert status == 0, err
    d = leverfit.diagnose(str(root / GEM8), goal_mrad_s=112.0)
    assert d.goal == json.loads(out)["mallaunch"]["goal"]


def test_batch_summary_carries_the_fit_goal(root, cli, tmp_path):
    out = tmp_path / "refit"
    status, _, err = cli("batch", root / "datasets/gem8", "-o", out, "--progress", "none", "--goal-mrad-s", "112")
    assert status in (0, 5), err
    rows = list(csv.DictReader(open(out / "summary.csv")))
    g = leverfit.fit(str(root / GEM8), goal_mrad_s=112.0).goal
    row = [r for r in rows if r["path"].endswith("lever.csv")][0]
    assert row["goal_decision"] == g["decision"]
    assert float(row["p_exceeds"]) == g["p_exceeds"]
    assert float(row["goal_mrad_s"]) == 112.0


@pytest.mark.parametrize("kwargs", [{"goal_mrad_s": 0.0}, {"goal_mrad_s": -3.0}, {"confidence": 0.5}, {"confidence": 1.0}])
def test_bad_goal_arguments_are_value_errors(root, kwargs):
    with pytest.raises(ValueError):
        leverfit.fit(str(root / GEM8), **kwargs)
