"""Builds the `leverfit` module (src/python/) with the project's CMake build and packages it.

    pip install --no-build-isolation .          # into the active (virtual) environment
    python3 -m build --wheel --no-isolation     # dist/leverfit-VERSION-*.whl

By default CMake configures and builds the target `leverfit` in build-pip/cmake (tests and
benchmarks off). LEVER_CMAKE_BUILD_DIR=DIR takes the module of an existing, configured build
tree instead (e.g. build/, CI's Release build): only `cmake --build DIR --target leverfit`
runs, which is a no-op when that tree is up to date. CMAKE_BUILD_PARALLEL_LEVEL sets the jobs.
"""
import os
import pathlib
import re
import shutil
import subprocess
import sys
import sysconfig

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = pathlib.Path(__file__).resolve().parent


def project_version():
    """The version of CMakeLists.txt's project(), the one source of it."""
    text = (ROOT / "CMakeLists.txt").read_text(encoding="utf-8")
    match = re.search(r"project\(lever_fit VERSION ([0-9.]+)", text)
    if not match:
        raise RuntimeError("setup.py: CMakeLists.txt: no 'project(lever_fit VERSION x.y.z'")
    return match.group(1)


def run(cmd):
    print("setup.py:", " ".join(map(str, cmd)), flush=True)
    subprocess.run([str(c) for c in cmd], check=True)


class CMakeExtension(Extension):
    def __init__(self, name):
        super().__init__(name, sources=[])


class CMakeBuild(build_ext):
    """build_ext through CMake: the module links the project's static libraries."""

    def build_extension(self, ext):
        given = os.environ.get("LEVER_CMAKE_BUILD_DIR")
        if given:
            tree = pathlib.Path(given).resolve()
            if not (tree / "CMakeCache.txt").is_file():
                raise RuntimeError(f"setup.py: LEVER_CMAKE_BUILD_DIR={given}: not a configured CMake build tree")
        else:
            tree = pathlib.Path(self.build_temp).resolve() / "cmake"
            self.configure(tree)
        run(["cmake", "--build", tree, "--target", "leverfit"])
        # The interpreter that builds the package must be the one the module was built for.
        built = tree / "python" / f"leverfit{sysconfig.get_config_var('EXT_SUFFIX')}"
        if not built.is_file():
            raise RuntimeError(f"setup.py: {built}: no module for this interpreter ({sys.executable}) "
                               "in the CMake tree (a sanitizer build, or LEVER_BUILD_PYTHON=OFF?)")
        target = pathlib.Path(self.get_ext_fullpath(ext.name))
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(built, target)

    def configure(self, tree):
        import pybind11  # the build requirement: Debian's python3-pybind11

        generator = ["-G", "Ninja"] if shutil.which("ninja") else []
        run(["cmake", "-S", ROOT, "-B", tree, *generator, "-DCMAKE_BUILD_TYPE=Release",
             "-DLEVER_BUILD_TESTS=OFF", "-DLEVER_BUILD_BENCHMARKS=OFF", "-DLEVER_BUILD_PYTHON=ON",
             f"-DPython3_EXECUTABLE={sys.executable}", f"-Dpybind11_DIR={pybind11.get_cmake_dir()}"])


(ROOT / "build-pip").mkdir(exist_ok=True)  # egg_info's folder must exist
setup(
    version=project_version(),
    ext_modules=[CMakeExtension("leverfit")],
    cmdclass={"build_ext": CMakeBuild},
    # Not build/: that is the CMake build tree of the README.
    options={"build": {"build_base": "build-pip"}, "egg_info": {"egg_base": "build-pip"}},
    zip_safe=False,
)
