#!/usr/bin/env bash
# The two packages, installed as a user would install them and used from outside the tree
# (docs/python.md, docs/architecture.md "The installed package"):
#  1. a wheel of `leverfit` (python3 -m build --wheel --no-isolation, from BUILD's module),
#     installed into a fresh `venv --system-site-packages`; the pytest suite runs against it
#     from another folder;
#  2. `cmake --install BUILD` into a fresh prefix; examples/cpp builds against it and its
#     GEM 8 mallaunch rate must be lever-fit's.
#   tools/package-test.sh [BUILD]     BUILD: a configured, built Release tree (default build)
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
root="$PWD"
build="$(realpath "${1:-build}")"
if [[ ! -f "$build/CMakeCache.txt" || ! -x "$build/lever-fit" ]]; then
  echo "package-test: $build: not a built CMake tree (build it first)" >&2
  exit 2
fi
# Debian's interpreter: a python3 earlier on PATH may lack numpy, pytest or setuptools.
python=/usr/bin/python3
scratch="$(mktemp -d "${TMPDIR:-/tmp}/lever-package.XXXXXX")"
trap 'rm -rf "$scratch"' EXIT

echo "package-test: wheel"
# Builds the module in $build (a no-op when it is up to date), packages it into the wheel.
LEVER_CMAKE_BUILD_DIR="$build" "$python" -m build --wheel --no-isolation --outdir "$scratch/dist" . \
  >"$scratch/wheel.log" 2>&1 || { cat "$scratch/wheel.log" >&2; exit 1; }
wheels=("$scratch"/dist/leverfit-*.whl)
echo "package-test: ${wheels[0]##*/} ($(stat -c %s "${wheels[0]}") bytes)"

"$python" -m venv --system-site-packages "$scratch/venv"
"$scratch/venv/bin/python" -m pip install --quiet --no-index --disable-pip-version-check "${wheels[0]}"
# From a folder that is neither the source nor the build tree, without PYTHONPATH.
(cd "$scratch" && env -u PYTHONPATH LEVERFIT_INSTALLED=1 LEVER_BINARY_DIR="$build" MPLBACKEND=Agg \
  "$scratch/venv/bin/python" -m pytest -q -p no:cacheprovider "$root/tests/python")

echo "package-test: cmake --install and examples/cpp (at $SECONDS s)"
# What the install takes (no-ops after the full build of test.sh).
cmake --build "$build" --target lever_shared lever-fit lever-sim leverfit >"$scratch/build.log" 2>&1 ||
  { cat "$scratch/build.log" >&2; exit 1; }
cmake --install "$build" --prefix "$scratch/prefix" >"$scratch/install.log"
# Every installed header stands on its own with what the config provides (Eigen, nlohmann_json):
# none includes a private detail/ header, which is not installed.
(cd "$scratch/prefix/include" && find lever -name '*.hpp' | sort | sed 's/.*/#include "&"/') >"$scratch/headers.cpp"
read -ra eigen_flags <<<"$(pkg-config --cflags eigen3)"
c++ -std=c++20 -fsyntax-only -Wall -Wextra -Wpedantic -Werror -I"$scratch/prefix/include" \
  "${eigen_flags[@]}" "$scratch/headers.cpp"
echo "package-test: $(grep -c include "$scratch/headers.cpp") installed headers compile"
cmake -S examples/cpp -B "$scratch/example" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$scratch/prefix" >"$scratch/example.log" 2>&1 || { cat "$scratch/example.log" >&2; exit 1; }
cmake --build "$scratch/example" >>"$scratch/example.log" 2>&1 || { cat "$scratch/example.log" >&2; exit 1; }
got="$("$scratch/example/fit_gem8" datasets/gem8/lever.csv)"
echo "$got"
# The same record through the installed lever-fit: its --json rate, printed as the example does.
want="$("$scratch/prefix/bin/lever-fit" datasets/gem8/lever.csv --json | "$python" -c '
import json, sys
r = json.load(sys.stdin)["mallaunch"]["rate_mrad_s"]
print("= %.1f +- %.1f mrad/s" % (r["value"], r["sigma"]))')"
if [[ "$got" != *"mallaunch |omega'| $want "* ]]; then
  echo "package-test: examples/cpp printed '$got', lever-fit --json says '$want'" >&2
  exit 1
fi
echo "package-test: both packages work ($SECONDS s)"
