"""Shared fixtures of the leverfit tests: the repository, the build tree (LEVER_BINARY_DIR,
default build/) and a runner for the lever-fit executable the messages are compared with.

The module under test is <build>/python/leverfit, unless LEVERFIT_INSTALLED=1: then it is the
one the interpreter imports without help (a pip-installed package, docs/python.md), and
<build>/python stays off sys.path."""
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BUILD = pathlib.Path(os.environ.get("LEVER_BINARY_DIR", ROOT / "build")).resolve()
INSTALLED = os.environ.get("LEVERFIT_INSTALLED") == "1"
if not INSTALLED and str(BUILD / "python") not in sys.path:
    sys.path.insert(0, str(BUILD / "python"))


def module_env(**extra):
    """The environment of a child interpreter that must import the same leverfit."""
    env = dict(os.environ, **extra)
    if not INSTALLED:
        env["PYTHONPATH"] = str(BUILD / "python")
    return env


class Cli:
    """Runs build/lever-fit; returns (status, stdout, stderr)."""

    def __init__(self, cwd):
        self.cwd = cwd

    def __call__(self, *args):
        r = subprocess.run([str(BUILD / "lever-fit"), *map(str, args)], cwd=self.cwd,
                           capture_output=True, text=True, check=False)
        return r.returncode, r.stdout, r.stderr


@pytest.fixture
def cli(tmp_path):
    return Cli(tmp_path)


@pytest.fixture
def root():
    return ROOT


@pytest.fixture
def build():
    return BUILD
