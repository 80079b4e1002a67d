#!/usr/bin/env bash
# Installs everything kerb needs to build, test and run, from Debian 12's packages only.
# This is the one list of dependencies: the README, .ci/run and new users all call this script.
set -euo pipefail

packages=(
  # toolchain
  g++ cmake ninja-build pkg-config
  # simulation and numerics
  libeigen3-dev libbullet-dev
  # headless rendering (Mesa's OSMesa on llvmpipe) and video files (FFmpeg with libx264 for H.264,
  # OpenCV's VideoWriter for the fallback codecs)
  libosmesa6-dev libopencv-dev libavcodec-dev libavformat-dev libswscale-dev
  # several processes or hosts: kerb compare and kerb train under mpirun (Open MPI)
  libopenmpi-dev openmpi-bin
  # command line, configuration, formatting
  libcli11-dev libtomlplusplus-dev libfmt-dev
  # tests and benchmarks (chromium: tests/cli/report_test.sh opens kerb compare's report.html headless)
  libgtest-dev libgmock-dev libbenchmark-dev chromium
  # fuzzing (tests/fuzz, the "fuzz" preset): clang and its libFuzzer runtime
  clang libclang-rt-14-dev
  # figures (kerb validate's plots)
  python3 python3-matplotlib
  # the Python module (import kerb) and its tests
  python3-dev pybind11-dev python3-numpy python3-pytest
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

sudo=""
if [ "$(id -u)" != 0 ]; then
  command -v sudo >/dev/null || { echo "install-deps: run as root or install sudo (missing: ${missing[*]})" >&2; exit 1; }
  sudo="sudo"
fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
