"""leverfit.fit reads the spreadsheet dialects of docs/formats.md as lever-fit does: the GEM 8
record saved with ';' and decimal commas, or with tabs, gives the comma file's report, byte for
byte (each in a folder of its own under the same name, so that even the source path agrees)."""
import leverfit


def convert(text, delimiter, mark, padding):
    """The record with `# rocket: gem8`, its rows in the dialect, its metadata lines padded."""
    out = []
    for line in text.splitlines():
        if line.startswith("#"):
            if line.startswith("# rocket:"):
                line = "# rocket: gem8"
            if line.startswith("# t_eog_ms:"):
                line = line.replace(".", mark)
            out.append(line + padding)
        else:
            out.append(line.replace(",", "\0").replace(".", mark).replace("\0", delimiter))
    return "\n".join(out) + "\n"


def test_dialects_fit_as_the_comma_file(root, tmp_path, monkeypatch):
    text = (root / "datasets" / "gem8" / "lever.csv").read_text()
    variants = {"comma": convert(text, ",", ".", ""), "semicolon": convert(text, ";", ",", ";;"),
                "tab": convert(text, "\t", ".", "\t\t")}
    assert "\n0,000;0,9342;0,0387\n" in variants["semicolon"]
    assert "\n0.000\t0.9342\t0.0387\n" in variants["tab"]
    reports = {}
    for name, content in variants.items():
        folder = tmp_path / name
        folder.mkdir()
        (folder / "lever.csv").write_text(content)
        monkeypatch.chdir(folder)
        reports[name] = leverfit.fit("lever.csv").to_json()
    assert reports["semicolon"] == reports["comma"]
    assert reports["tab"] == reports["comma"]
