#!/usr/bin/env bash
# Installs every Debian package that vlic's build, tests and demo need
# (scripts/web-deps.sh then installs the browser tests' one npm package).
# Idempotent: does nothing when all are present; runs `apt-get update` only when
# something is missing. Needs root (or sudo) only in that case.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libegl-dev libgl-dev libegl-mesa0 libgl1-mesa-dri
  libglm-dev
  libopenimageio-dev
  libopenvdb-dev libboost-iostreams-dev libboost-dev libtbb-dev libblosc-dev zlib1g-dev
  libboost-system-dev
  nlohmann-json3-dev
  libmeshoptimizer-dev
  # Mesh files of scenes (OBJ, PLY, STL), read in scene/src/mesh_file.cpp.
  libassimp-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libspdlog-dev libfmt-dev libcli11-dev
  # The fuzz targets (label fuzz, scripts/fuzz.sh): clang and its libFuzzer/sanitizer runtimes.
  clang libclang-rt-14-dev
  # CI's format check (scripts/check-format.sh).
  clang-format
  # The browser tests (label web): Debian's Chromium, driven by npm's playwright-core.
  chromium
)
# Node.js and npm: a machine may have them from elsewhere (NodeSource's nodejs carries npm);
# Debian's packages otherwise.
command -v node >/dev/null || packages+=(nodejs)
command -v npm >/dev/null || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
sudo=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install-deps: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  sudo="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps: done"
