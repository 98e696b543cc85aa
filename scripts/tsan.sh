#!/usr/bin/env bash
# ThreadSanitizer run of the threaded code that needs no libtorch: the lock-protected queue (core) and the
# tracker with its local-mapping and loop-closing threads (tests/tracking/test_tracker_synthetic.cpp, its
# threaded run included), in their own clang-14 build folder. OpenMP, OpenCV and Ceres are not instrumented,
# so they run at one thread (OMP_NUM_THREADS=1, OPENCV_FOR_THREADS_NUM=1); scripts/tsan.supp may name only
# third-party frames. The mapper's thread needs libtorch (not instrumented in Debian's build): not covered here.
#   scripts/tsan.sh [BUILD_DIR]     (default build-tsan)
# One line per test binary and a summary; exits 1 on any ThreadSanitizer report or test failure.
set -uo pipefail
cd "$(dirname "$0")/.."
B=${1:-build-tsan}
TARGETS=(core_foundation_tests test_tracking_system)
GEN=(); command -v ninja >/dev/null && GEN=(-G Ninja)
if [[ ! -f "$B/CMakeCache.txt" ]]; then
  CC=clang-14 CXX=clang++-14 cmake -S . -B "$B" "${GEN[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS="-fsanitize=thread -fno-omit-frame-pointer -gline-tables-only -O1" \
    -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" -DGEOGS_WITH_CUDA=OFF -DGEOGS_WITH_VIEWER=OFF \
    > "$B.configure.log" 2>&1 || { echo "tsan.sh: configure failed (see $B.configure.log)" >&2; exit 2; }
fi
cmake --build "$B" -j "$(nproc)" --target "${TARGETS[@]}" > "$B.build.log" 2>&1 ||
  { echo "tsan.sh: build failed (see $B.build.log)" >&2; exit 2; }
export OMP_NUM_THREADS=1 OPENCV_FOR_THREADS_NUM=1
export TSAN_OPTIONS="halt_on_error=0 second_deadlock_stack=1 suppressions=$PWD/scripts/tsan.supp"
fail=0
for t in "${TARGETS[@]}"; do
  log="$B/$t.tsan.log"
  start=$(date +%s)
  if "$B/bin/$t" > "$log" 2>&1; then status=ok; else status=FAIL; fail=1; fi
  reports=$(grep -c "WARNING: ThreadSanitizer" "$log")
  (( reports > 0 )) && fail=1
  echo "$t: $status, $(grep -oE '[0-9]+ tests? from [0-9]+ test suites? ran' "$log" | tail -1), ThreadSanitizer reports $reports, $(( $(date +%s) - start )) s (log $log)"
done
echo "tsan.sh: $([[ $fail == 0 ]] && echo clean || echo 'REPORTS OR FAILURES (see the logs)')"
exit $fail
