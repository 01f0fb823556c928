"""The example scripts run and produce what they say (so that they cannot rot)."""
import subprocess
import sys

from conftest import ROOT, module_env


def test_fit_gem8_example_writes_a_png(tmp_path):
    out = tmp_path / "gem8.png"
    env = module_env(MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, str(ROOT / "examples/fit_gem8.py"), str(out)], env=env,
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert "alpha_z" in r.stdout and "mallaunch" in r.stdout
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
