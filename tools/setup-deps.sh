#!/usr/bin/env bash
# Installs the Debian 12 packages lever-fit builds and tests with. Idempotent: when every
# package is already installed it only runs dpkg-query and exits, so test.sh can always call it.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git clang libclang-rt-14-dev
  libceres-dev libeigen3-dev libfmt-dev catch2 libcli11-dev libtomlplusplus-dev
  nlohmann-json3-dev libboost-dev libtbb-dev libplplot-dev plplot-driver-cairo libbenchmark-dev
  valgrind python3-dev python3-pybind11 python3-numpy python3-pytest python3-matplotlib
  python3-venv python3-setuptools python3-wheel python3-build
  # the browser check of the HTML pages (tools/browser_check.py): headless Chromium, and PIL
  # to read its screenshots
  chromium python3-pil
)

is_installed() {
  [[ "$(dpkg-query -W -f='${db:Status-Status}' "$1" 2>/dev/null || true)" == installed ]]
}

missing=()
for p in "${packages[@]}"; do
  is_installed "$p" || missing+=("$p")
done
if ((${#missing[@]} == 0)); then
  echo "setup-deps: all ${#packages[@]} packages already installed"
  exit 0
fi
echo "setup-deps: installing ${missing[*]}"

# Root runs apt directly (containers often have no sudo); others need sudo.
as_root=()
if ((EUID != 0)); then
  if command -v sudo >/dev/null 2>&1; then
    as_root=(sudo)
  else
    echo "setup-deps: not root and no sudo; install as root: ${missing[*]}" >&2
    exit 1
  fi
fi

# Refresh the package lists only when apt does not know a package we need (fresh images
# ship without lists); otherwise the install can go ahead with the lists we have.
needs_update=false
for p in "${missing[@]}"; do
  candidate="$(apt-cache policy "$p" 2>/dev/null | awk '/Candidate:/ {print $2}')"
  if [[ -z "$candidate" || "$candidate" == "(none)" ]]; then
    needs_update=true
    break
  fi
done
if $needs_update; then
  "${as_root[@]}" apt-get update
fi

"${as_root[@]}" env DEBIAN_FRONTEND=noninteractive \
  apt-get install -y --no-install-recommends "${missing[@]}"
