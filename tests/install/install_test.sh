#!/usr/bin/env bash
# cmake --install of a kerb build into a fresh prefix, then an outside project (tests/install/consumer)
# configured with find_package(kerb), built against the installed tree alone and run; and the installed
# CLI and Python package. Usage: install_test.sh BUILD_DIR [CXX_FLAGS [EXE_LINKER_FLAGS]] (the build's own,
# e.g. the sanitizers', which an outside project linking its static libraries needs too).
set -euo pipefail
build=$1
cxx_flags=${2:-}
linker_flags=${3:-}
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build" --prefix "$work/prefix" > "$work/install.log"
test -f "$work/prefix/lib/cmake/kerb/kerbConfig.cmake" || { echo "no kerbConfig.cmake installed"; exit 1; }
test -f "$work/prefix/include/kerb/tasks/task.hpp" || { echo "no headers installed"; exit 1; }
test -f "$work/prefix/share/kerb/assets/presets/intersection.toml" || { echo "no assets installed"; exit 1; }
cmake -S "$here/consumer" -B "$work/consumer" -G Ninja -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_FLAGS="$cxx_flags" -DCMAKE_EXE_LINKER_FLAGS="$linker_flags" > "$work/configure.log" ||
  { cat "$work/configure.log"; exit 1; }
cmake --build "$work/consumer" > "$work/build.log" || { cat "$work/build.log"; exit 1; }
# The installed tree's own assets (the variable set, as an installed kerb uses them once the source is gone).
out=$(KERB_ASSETS="$work/prefix/share/kerb/assets" "$work/consumer/consumer")
echo "$out"
grep -q "task intersection: 6 observations, 3 actions" <<< "$out" || { echo "unexpected consumer output"; exit 1; }
grep -q "kerb_training: kerb " <<< "$out" || { echo "the consumer did not reach kerb::training"; exit 1; }
grep -q "kerb_studies: constant speed collides" <<< "$out" || { echo "the consumer did not reach kerb::studies"; exit 1; }
KERB_ASSETS="$work/prefix/share/kerb/assets" "$work/prefix/bin/kerb" eval --task intersection --episodes 5 > "$work/eval.txt"
grep -q "collisions" "$work/eval.txt" || { echo "the installed CLI did not evaluate"; cat "$work/eval.txt"; exit 1; }
# The installed CLI draws with its installed render module (<prefix>/lib/kerb).
KERB_ASSETS="$work/prefix/share/kerb/assets" "$work/prefix/bin/kerb" render --task lane_keeping --width 64 --height 48 \
  --set env.max_episode_steps=5 --out "$work/render.mp4" > "$work/render.txt" ||
  { echo "the installed CLI did not render"; cat "$work/render.txt"; exit 1; }
test -s "$work/render.mp4" || { echo "the installed CLI wrote no video"; exit 1; }
if [ -d "$work/prefix/lib/python3/dist-packages/kerb" ]; then
  PYTHONPATH="$work/prefix/lib/python3/dist-packages" /usr/bin/python3 -c \
    'import kerb; e = kerb.make("lane_keeping"); o, _ = e.reset(seed=1); assert o.shape == (2,); print("python: kerb", kerb.__file__)'
fi
echo "install test: ok"
