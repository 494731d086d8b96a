#!/usr/bin/env bash
# Installs every Debian package ipress needs to build, test and run. Idempotent: quiet and quick
# when everything is present. Set IPRESS_WITH_PYTHON=1 to also install the fixture generator's
# packages (python3-torch & co.; needed only by scripts/make_golden.py, never by the tests), and
# IPRESS_WITH_FUZZ=1 clang-14 with libFuzzer for the fuzz targets.
set -euo pipefail

packages=(
  cmake g++ make pkg-config git
  libeigen3-dev libhdf5-dev hdf5-tools libopencv-dev libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev nlohmann-json3-dev
  libmujoco-dev libqhull-dev libosmesa6-dev
  libboost-math-dev libsoxr-dev libsndfile1-dev
  libasound2-dev
  libopenmpi-dev openmpi-bin
)
if [ "${IPRESS_WITH_FUZZ:-0}" = "1" ]; then
  # The libFuzzer targets (scripts/test.sh with IPRESS_FUZZ=ON): clang, its fuzzer runtime and
  # the OpenMP runtime clang links.
  packages+=(clang-14 libfuzzer-14-dev libomp-14-dev)
fi
if [ "${IPRESS_WITH_PYTHON:-0}" = "1" ]; then
  # libopenblas0-pthread: without it Debian's torch runs its matrix products on the reference BLAS,
  # which makes PyTorch comparison figures meaningless (bench/RESULTS.md).
  packages+=(python3-torch python3-torchaudio python3-torchvision python3-scipy python3-h5py python3-numpy
             libopenblas0-pthread)
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0

echo "install-deps: installing ${#missing[@]} package(s): ${missing[*]}"
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then
    SUDO=sudo
  else
    echo "install-deps: not root and no sudo; as root run:" >&2
    echo "  apt-get update && apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
else
  SUDO=
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps: done"
