#!/usr/bin/env bash
# The README's test command: installs dependencies, configures, builds and runs the CPU test suite.
#   scripts/test.sh                 # everything (BUILD_DIR=build, JOBS=nproc)
#   CTEST_ARGS="-R Rasterizer" scripts/test.sh
# GPU tests (ctest label `gpu`) are excluded here; run them on a GPU machine with `ctest -L gpu`.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
JOBS=${JOBS:-$(nproc)}
bash scripts/install_deps.sh
GEN=()
command -v ninja >/dev/null && GEN=(-G Ninja)
if [[ ! -f "$BUILD_DIR/CMakeCache.txt" ]]; then
  cmake -S . -B "$BUILD_DIR" "${GEN[@]}" -DCMAKE_BUILD_TYPE=Release ${CMAKE_ARGS:-}
fi
cmake --build "$BUILD_DIR" -j "$JOBS"
cd "$BUILD_DIR"
ctest --output-on-failure -LE gpu -j "$JOBS" --timeout 900 ${CTEST_ARGS:-}
