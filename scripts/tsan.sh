#!/usr/bin/env bash
# ThreadSanitizer run of the threaded code, in its own clang-14 build folder: the lock-protected queue (core),
# the tracker with its local-mapping and loop-closing threads (tests/tracking/test_tracker_synthetic.cpp, its
# threaded run included), the Gaussian mapper's thread (mapper_thread_tests: GaussianMapper.* with the
# threaded runs, stop, finish and map resets), and the whole system in one process (tum_rgbd, threaded: the
# tracking thread, local mapping, loop closing and the mapper thread over a generated 60-frame sequence).
# OpenMP, OpenCV, Ceres and libtorch are not instrumented, so they run at one thread (OMP_NUM_THREADS=1,
# OPENCV_FOR_THREADS_NUM=1); races inside them are not seen, ours against each other are (our mutexes and
# condition variables go through TSan's pthread interceptors). scripts/tsan.supp may name only third-party
# frames. TSAN_SKIP_MAPPER=1 keeps to the libtorch-free targets (much quicker to build).
#   scripts/tsan.sh [BUILD_DIR]     (default build-tsan)
# One line per test binary and a summary; exits 1 on any ThreadSanitizer report or test failure.
set -uo pipefail
cd "$(dirname "$0")/.."
B=${1:-build-tsan}
TARGETS=(core_tests tracking_system_tests)
[[ "${TSAN_SKIP_MAPPER:-0}" == 1 ]] || TARGETS+=(mapper_thread_tests generate_synthetic tum_rgbd)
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
  [[ $t == generate_synthetic || $t == tum_rgbd ]] && continue  # the system run below
  log="$B/$t.tsan.log"
  start=$(date +%s)
  if "$B/bin/$t" > "$log" 2>&1; then status=ok; else status=FAIL; fail=1; fi
  reports=$(grep -c "WARNING: ThreadSanitizer" "$log")
  (( reports > 0 )) && fail=1
  echo "$t: $status, $(grep -oE '[0-9]+ tests? from [0-9]+ test suites? ran' "$log" | tail -1), ThreadSanitizer reports $reports, $(( $(date +%s) - start )) s (log $log)"
done
if [[ "${TSAN_SKIP_MAPPER:-0}" != 1 ]]; then
  # The whole system, threaded (not --deterministic): tracking in this thread, local mapping, loop closing
  # and the mapper in theirs; a 60-frame 320x240 generated sequence, a small fixed mapping budget.
  W=$B/tsan_system; rm -rf "$W"; mkdir -p "$W"
  "$B/bin/generate_synthetic" --out "$W/seq" --format tum --frames 60 --width 320 --height 240 --seed 5 \
    > "$W/generate.log" 2>&1 || { echo "tsan.sh: generate_synthetic failed (see $W/generate.log)"; fail=1; }
  { cat "$W/seq/camera.yaml"; grep -E '^(ORBextractor\.|Stereo\.|Camera\.fps|Camera\.RGB)' cfg/orb_slam3/sevenscenes.yaml; } > "$W/camera.yaml"
  printf 'keyframes: {}\noptimization: {}\ndensification: {}\nseeding: {}\nerror_guided:\n  enabled: true\n  period: 20\ntraining:\n  budget: fixed_per_keyframe\n  iterations_per_keyframe: 30\n  resolution_scale: 0.5\noutput:\n  save_keyframe_renders: false\n' > "$W/mapper.yaml"
  log="$B/tum_rgbd.tsan.log"; start=$(date +%s)
  if "$B/bin/tum_rgbd" "$W/camera.yaml" "$W/mapper.yaml" "$W/seq" "$W/out" --quiet > "$log" 2>&1; then status=ok; else status=FAIL; fail=1; fi
  reports=$(grep -c "WARNING: ThreadSanitizer" "$log")
  (( reports > 0 )) && fail=1
  echo "tum_rgbd (whole system, threaded, 60 frames): $status, ThreadSanitizer reports $reports, $(( $(date +%s) - start )) s (log $log)"
fi
echo "tsan.sh: $([[ $fail == 0 ]] && echo clean || echo 'REPORTS OR FAILURES (see the logs)')"
exit $fail
