"""Every bad-input class the CLI tests (tests/test_cli_fit.cpp, tests/test_lever_csv.cpp) has a
Python counterpart: the exception's text is the line lever-fit prints after "lever-fit: ",
and the exception class matches the exit status (3 InputError, 4 FitError). Arrays in: the
same rows as arrays give the same problem text as the file (only the location differs)."""
import math
import re

import numpy as np
import pytest

import leverfit

GOOD = "# rocket: gem8\ntime_ms,pitch_mrad,yaw_mrad\n"

# (file name, text): the bad files of test_cli_fit.cpp's "bad input files exit 3" case.
BAD_FILES = [
    ("empty.csv", ""),
    ("header_only.csv", GOOD),
    ("unknown_column.csv", "# rocket: gem8\ntime_ms,pitch_mrad,roll_mrad\n0,1,2\n"),
    ("two_time.csv", "# rocket: gem8\ntime_ms,time_s,pitch_mrad\n0,0,1\n"),
    ("unitless.csv", "# rocket: gem8\ntime,pitch_mrad\n0,1\n"),
    ("non_numeric.csv", GOOD + "0,1,2\n1,abc,3\n"),
    ("nan.csv", GOOD + "0,1,2\n1,nan,3\n"),
    ("inf.csv", GOOD + "0,1,2\n1,2,inf\n"),
    ("decreasing.csv", GOOD + "0,1,2\n5,1,2\n3,1,2\n"),
    ("duplicate.csv", GOOD + "0,1,2\n5,1,2\n5,1,2\n"),
    ("before_eog.csv", "# rocket: gem8\n# t_eog_ms: 10\ntime_ms,pitch_mrad,yaw_mrad\n5,1,2\n10,1,2\n"),
    ("five.csv", GOOD + "0,0.9,0.0\n10,-1.0,0.4\n20,-2.5,\n"),
    ("no_rocket.csv", "time_ms,pitch_mrad,yaw_mrad\n0,1,2\n"),
    ("missing_rocket_file.csv", "# rocket: nowhere.toml\ntime_ms,pitch_mrad\n0,1\n"),
]


def cli_message(cli, *args):
    status, out, err = cli(*args)
    assert out == "" and err.count("\n") == 1 and err.startswith("lever-fit: "), err
    return status, err[len("lever-fit: "):].rstrip("\n")


def expect_same(cli, status_class, call, *cli_args):
    status, message = cli_message(cli, *cli_args)
    exc = {3: leverfit.InputError, 4: leverfit.FitError}[status]
    assert exc is status_class
    with pytest.raises(exc) as info:
        call()
    assert str(info.value) == message


@pytest.mark.parametrize("name,text", BAD_FILES, ids=[n for n, _ in BAD_FILES])
def test_bad_file_raises_the_cli_message(cli, tmp_path, monkeypatch, name, text):
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_text(text)
    expect_same(cli, leverfit.InputError, lambda: leverfit.fit(name), name)


def test_missing_file(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    expect_same(cli, leverfit.InputError, lambda: leverfit.fit("does_not_exist.csv"), "does_not_exist.csv")


def test_rocket_file_with_negative_mass(cli, tmp_path, root, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = (root / "datasets/gem8.toml").read_text()
    text = re.sub(r"mass_kg = [0-9.]+", "mass_kg = -50.51", text, count=1)
    (tmp_path / "bad_rocket.toml").write_text(text)
    data = str(root / "datasets/gem8/lever.csv")
    expect_same(cli, leverfit.InputError, lambda: leverfit.fit(data, rocket="bad_rocket.toml"), data, "--rocket", "bad_rocket.toml")
    with pytest.raises(leverfit.InputError) as info:
        leverfit.Rocket.from_toml("bad_rocket.toml")
    assert "bad_rocket.toml" in str(info.value)


def test_not_identifiable_fit_is_a_fit_error(cli, tmp_path, root, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = re.sub(r"thrust_N = [0-9.e+]+", "thrust_N = 0.0", (root / "datasets/gem8.toml").read_text())
    (tmp_path / "no_thrust.toml").write_text(text)
    data = str(root / "datasets/gem8/lever.csv")
    expect_same(cli, leverfit.FitError, lambda: leverfit.fit(data, rocket="no_thrust.toml"), data, "--rocket", "no_thrust.toml")
    # Fixing the misalignment makes it a valid fit, as with --fix.
    f = leverfit.fit(data, rocket="no_thrust.toml", fix={"alpha_y": 0.0, "alpha_z": 0.0})
    assert f.sigmas[4] == 0.0 and f.sigmas[5] == 0.0 and f.fixed == [False] * 4 + [True] * 2


@pytest.mark.parametrize("kwargs", [
    dict(method="newton"), dict(fix={"alpha": 1.0}), dict(fix={"alpha_z": math.nan}), dict(loss="huber"),
    dict(loss="l1:1"), dict(t_max_ms=-5.0), dict(pitch_noise_mrad=0.0),
])
def test_bad_options_are_value_errors(root, kwargs):
    # The CLI's usage errors (exit 2) are the caller's mistakes: ValueError, not InputError.
    with pytest.raises(ValueError) as info:
        leverfit.fit(root / "datasets/gem8/lever.csv", **kwargs)
    assert not isinstance(info.value, leverfit.InputError)


def problem(message):
    """The text after 'SOURCE[:LINE[:COL]]: '."""
    return re.sub(r"^.*?(:\d+)*: ", "", message, count=1)


# Rows given as arrays and as the equivalent file: the same problem text.
BAD_ROWS = [
    ("decreasing", {"time_ms": [0, 5, 3], "pitch_mrad": [1, 1, 1], "yaw_mrad": [2, 2, 2]}, 0.0),
    ("duplicate", {"time_ms": [0, 5, 5], "pitch_mrad": [1, 1, 1], "yaw_mrad": [2, 2, 2]}, 0.0),
    ("inf angle", {"time_ms": [0, 1], "pitch_mrad": [1, 2], "yaw_mrad": [2, math.inf]}, 0.0),
    ("no time", {"time_ms": [0, math.nan], "pitch_mrad": [1, 2]}, 0.0),
    ("before eog", {"time_ms": [5, 10], "pitch_mrad": [1, 1], "yaw_mrad": [2, 2]}, 10.0),
    ("no samples", {"time_ms": [0, 1], "pitch_mrad": [math.nan, math.nan]}, 0.0),
]


def as_csv(cols, t_eog_ms):
    lines = ["# rocket: gem8", f"# t_eog_ms: {t_eog_ms}", ",".join(cols)]
    for row in zip(*cols.values()):
        lines.append(",".join("" if (isinstance(v, float) and math.isnan(v)) else ("inf" if v == math.inf else repr(v))
                              for v in row))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("name,cols,t_eog_ms", BAD_ROWS, ids=[n for n, _, _ in BAD_ROWS])
def test_bad_arrays_raise_the_loaders_problem(cli, tmp_path, name, cols, t_eog_ms):
    (tmp_path / "rows.csv").write_text(as_csv(cols, t_eog_ms))
    status, message = cli_message(cli, "rows.csv")
    assert status == 3
    arrays = {k: np.array(v, dtype=float) for k, v in cols.items()}
    arrays["t_eog_ms"] = t_eog_ms
    with pytest.raises(leverfit.InputError) as info:
        leverfit.fit(arrays, rocket="gem8")
    got = problem(str(info.value))
    assert str(info.value).startswith("<arrays>")
    # The file names the flag, the arrays the keyword; otherwise the same words. A line quoted
    # inside the words (a data-quality finding's) is the file's line there and the row here:
    # as_csv writes three lines before the first row.
    in_rows = re.sub(r"line (\d+)", lambda m: f"line {int(m.group(1)) - 3}", problem(message))
    assert got == in_rows  # the library's words, the same in every front end


@pytest.mark.parametrize("cols,words", [
    ({"time_ms": [0.0], "roll_mrad": [1.0]}, "unknown column 'roll_mrad'"),
    ({"time_ms": [0.0], "time_s": [0.0], "pitch_mrad": [1.0]}, "two time columns"),
    ({"pitch_mrad": [1.0]}, "no time column"),
    ({"time_ms": [0.0]}, "no angle column"),
    ({"time_ms": [0.0, 1.0], "pitch_mrad": [1.0]}, "equal lengths"),
    ({"time_ms": [], "pitch_mrad": []}, "no data rows"),
])
def test_bad_array_columns(cols, words):
    with pytest.raises(leverfit.InputError, match=re.escape(words)):
        leverfit.fit({k: np.array(v) for k, v in cols.items()}, rocket="gem8")


def test_arrays_without_a_rocket_name_the_presets():
    with pytest.raises(leverfit.InputError, match="gem7, gem8"):
        leverfit.fit({"time_ms": np.arange(10.0), "pitch_mrad": np.ones(10)})
