#!/usr/bin/env bash
# libFuzzer runs of the fuzz targets in tests/fuzz/ (readers of untrusted files; no libtorch), built with
# Debian's clang-14 and -fsanitize=fuzzer,address,undefined in their own build folder.
#   scripts/fuzz.sh                      # CI mode: every target for a fixed -runs=N -seed=1 (N = FUZZ_RUNS, 20000)
#   scripts/fuzz.sh --runs N             # the same with N runs per target
#   scripts/fuzz.sh --time S             # S seconds per target (-max_total_time), exploring beyond the seeds
#   options: --build DIR (default build-fuzz)  --targets "image ply_header ..."  --jobs J (build jobs)
#   ply_load (the whole of loadPly, libtorch included) is not among the default targets (its build compiles the
#   mapper with the sanitizers): name it, --targets ply_load
# Prints one row per target (time, executions, crashes) and exits 1 if any target crashed, leaked, hung
# (-timeout=10 s per input), reported a sanitizer error or broke a property; 2 if it could not build.
# A crashing input is written to DIR/fuzz-artifacts/<target>/; once fixed, it belongs in
# tests/fuzz/regressions/<target>/, which the normal build replays (ctest fuzz_replay_<target>).
# Each target's working corpus is DIR/fuzz-corpus/<target>/ (libFuzzer adds to the first corpus folder only,
# so tests/fuzz/corpus/ is never written); CI mode empties it first, so that a run depends on the seeds only.
# The build folder is shareable with scripts/sanitizers.sh (scripts/ci_sanitizers.sh does that).
set -uo pipefail
cd "$(dirname "$0")/.."
B=build-fuzz
MODE=runs
RUNS=${FUZZ_RUNS:-20000}
SECONDS_PER_TARGET=0
JOBS=$(nproc)
ALL_TARGETS=(camera_file mapper_options trajectory keyframe_log dataset_lists image ply_header)
TARGETS=("${ALL_TARGETS[@]}")
while [[ $# -gt 0 ]]; do
  case $1 in
    --runs) MODE=runs; RUNS=$2; shift 2 ;;
    --time) MODE=time; SECONDS_PER_TARGET=$2; shift 2 ;;
    --build) B=$2; shift 2 ;;
    --targets) read -r -a TARGETS <<< "$2"; shift 2 ;;
    --jobs) JOBS=$2; shift 2 ;;
    *) echo "usage: scripts/fuzz.sh [--runs N | --time SECONDS_PER_TARGET] [--build DIR] [--targets \"...\"] [--jobs J]" >&2
       exit 2 ;;
  esac
done
CXX=${FUZZ_CXX:-clang++-14}
CC=${FUZZ_CC:-clang-14}
command -v "$CXX" >/dev/null || { echo "fuzz.sh: $CXX not found (Debian: apt-get install clang-14)" >&2; exit 2; }
# fuzzer-no-link: coverage instrumentation for every library the targets link (libFuzzer itself is linked into
# the targets only, tests/fuzz/CMakeLists.txt). -gline-tables-only: file:line in reports at a fraction of -g's
# compile time. UBSan stays recoverable in the build so that scripts/ubsan.supp applies; halt_on_error below
# makes every report that is not suppressed fatal.
FLAGS="-fsanitize=address,undefined,fuzzer-no-link -fno-omit-frame-pointer -gline-tables-only -O1"
GEN=(); command -v ninja >/dev/null && GEN=(-G Ninja)
mkdir -p "$B"
if [[ ! -f "$B/CMakeCache.txt" ]]; then
  cmake -S . -B "$B" "${GEN[@]}" -DCMAKE_BUILD_TYPE= -DCMAKE_C_COMPILER="$CC" -DCMAKE_CXX_COMPILER="$CXX" \
    -DCMAKE_C_FLAGS="$FLAGS" -DCMAKE_CXX_FLAGS="$FLAGS" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
    -DGEOGS_WITH_CUDA=OFF -DGEOGS_FUZZ=ON > "$B/fuzz-configure.log" 2>&1 ||
    { echo "fuzz.sh: configure failed (see $B/fuzz-configure.log)" >&2; exit 2; }
fi
grep -q '^GEOGS_FUZZ:BOOL=ON' "$B/CMakeCache.txt" ||
  { echo "fuzz.sh: $B is not a GEOGS_FUZZ=ON build folder (use another --build)" >&2; exit 2; }
cmake --build "$B" -j "$JOBS" --target "${TARGETS[@]/#/fuzz_}" > "$B/fuzz-build.log" 2>&1 ||
  { echo "fuzz.sh: build failed (see $B/fuzz-build.log)" >&2; exit 2; }
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:suppressions=$PWD/scripts/ubsan.supp
fail=0
rows=()
for t in "${TARGETS[@]}"; do
  work="$B/fuzz-corpus/$t" art="$B/fuzz-artifacts/$t" log="$B/fuzz-$t.log"
  seeds=$t  # the seed corpus and regressions: ply_load (the whole loadPly) shares ply_header's PLY files
  [[ $t == ply_load ]] && seeds=ply_header
  mkdir -p "$art" "tests/fuzz/regressions/$seeds"
  if [[ $MODE == runs ]]; then
    rm -rf "$work"; mkdir -p "$work"
    limit=(-runs="$RUNS" -seed=1)
  else
    mkdir -p "$work"
    limit=(-max_total_time="$SECONDS_PER_TARGET")
  fi
  start=$(date +%s)
  # -max_len: the seeds are below 4 kB except the mapper files (~7 kB); -timeout: an input taking 10 s is a hang;
  # -rss_limit_mb / -malloc_limit_mb: an allocation of more than 2 GB from a file of a few kB is a finding.
  "$B/bin/fuzz_$t" "${limit[@]}" -max_len=8192 -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$art/" "$work" "tests/fuzz/corpus/$seeds" "tests/fuzz/regressions/$seeds" \
    > "$log" 2>&1
  rc=$?
  secs=$(( $(date +%s) - start ))
  execs=$(grep -oE 'stat::number_of_executed_units: [0-9]+' "$log" | awk '{print $2}' | tail -1)
  [[ -n $execs ]] || execs=$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#')
  crashes=0
  if [[ $rc != 0 ]]; then crashes=1; fail=1; fi
  artifact=$(grep -oE "Test unit written to [^ ]+" "$log" | tail -1 | sed 's/Test unit written to //')
  rows+=("$(printf '%-16s %6s s %12s %8s  %s' "$t" "$secs" "${execs:-?}" "$crashes" "${artifact:+$artifact (log $log)}")")
done
printf '%-16s %8s %12s %8s\n' target time executions crashes
printf '%s\n' "${rows[@]}"
echo "fuzz.sh ($MODE$([[ $MODE == runs ]] && echo " $RUNS, seed 1" || echo " ${SECONDS_PER_TARGET} s per target")): $([[ $fail == 0 ]] && echo 'no crash' || echo 'CRASHES (see the logs)')"
exit $fail
