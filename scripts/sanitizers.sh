#!/usr/bin/env bash
# ASan + UBSan run of the test binaries that need no libtorch (core, datasets, the tracker, the system
# layer's unit tests and the CPU rasterizer), in their own build folder. libtorch's own code is not
# instrumented (its Debian build is not), so the mapper's tests are left out here.
#   scripts/sanitizers.sh [BUILD_DIR]     (default build-asan; GCC, ~14 min to build on 2 cores)
# A BUILD_DIR that is already configured is used as it is: scripts/ci_sanitizers.sh passes the clang-14
# folder that scripts/fuzz.sh configured (same sanitizers, plus libFuzzer's coverage instrumentation).
# Prints one line per test binary and a summary line; exits 1 if any sanitizer report or test failure.
set -uo pipefail
cd "$(dirname "$0")/.."
B=${1:-build-asan}
TARGETS=(core_tests datasets_tests tracking_unit_tests system_unit_tests raster_cpu_tests)
# UBSan reports stay recoverable in the build so that scripts/ubsan.supp (third-party frames only) applies;
# halt_on_error below still stops at the first report that is not suppressed.
FLAGS="-fsanitize=address,undefined -fno-omit-frame-pointer -g -O1"
GEN=(); command -v ninja >/dev/null && GEN=(-G Ninja)
if [[ ! -f "$B/CMakeCache.txt" ]]; then
  cmake -S . -B "$B" "${GEN[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS="$FLAGS" \
    -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" > "$B.configure.log" 2>&1 ||
    { echo "sanitizers.sh: configure failed (see $B.configure.log)" >&2; exit 2; }
fi
cmake --build "$B" -j "$(nproc)" --target "${TARGETS[@]}" > "$B.build.log" 2>&1 ||
  { echo "sanitizers.sh: build failed (see $B.build.log)" >&2; exit 2; }
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:halt_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:suppressions=$PWD/scripts/ubsan.supp
fail=0
for t in "${TARGETS[@]}"; do
  log="$B/$t.sanitizers.log"
  start=$(date +%s)
  if "$B/bin/$t" > "$log" 2>&1; then status=ok; else status=FAIL; fail=1; fi
  reports=$(grep -c "ERROR: AddressSanitizer\|runtime error:\|ERROR: LeakSanitizer" "$log")
  echo "$t: $status, $(grep -oE '[0-9]+ tests? from [0-9]+ test suites? ran' "$log" | tail -1), sanitizer reports $reports, $(( $(date +%s) - start )) s (log $log)"
done
echo "sanitizers.sh: $([[ $fail == 0 ]] && echo clean || echo 'FAILURES (see the logs)')"
exit $fail
