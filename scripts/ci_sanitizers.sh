#!/usr/bin/env bash
# CI's sanitizer step (.ci/run runs it after scripts/test.sh): the fixed-seed fuzz runs (scripts/fuzz.sh,
# -runs=FUZZ_RUNS -seed=1) and the ASan+UBSan run of the libtorch-free test binaries (scripts/sanitizers.sh),
# both from ONE clang-14 build folder: fuzz.sh configures it (clang, -fsanitize=address,undefined,
# fuzzer-no-link, -gline-tables-only -O1) and sanitizers.sh, finding it configured, builds its test binaries
# there too, so geogs_core and geogs_datasets are compiled once. clang at -O1 without full debug info
# builds this folder in a fraction of the time GCC's -O2 -g sanitizer build takes (the tracker's
# optimizer.cpp: 26 s against 340 s on the 2-core CI machine): about 9 minutes in all from a clean folder
# (RELIABILITY.md, "Sanitizers and fuzzing in CI").
#   scripts/ci_sanitizers.sh [BUILD_DIR]    (default build-ci-san)
# Exits 1 if either part found something, 2 if either could not build.
set -uo pipefail
cd "$(dirname "$0")/.."
B=${1:-build-ci-san}
start=$(date +%s)
bash scripts/fuzz.sh --build "$B"
fuzz_rc=$?
fuzz_end=$(date +%s)
bash scripts/sanitizers.sh "$B"
san_rc=$?
end=$(date +%s)
echo "ci_sanitizers.sh: fuzz.sh $(( fuzz_end - start )) s (rc $fuzz_rc), sanitizers.sh $(( end - fuzz_end )) s (rc $san_rc), $(( end - start )) s in all"
(( fuzz_rc == 2 || san_rc == 2 )) && exit 2
(( fuzz_rc != 0 || san_rc != 0 )) && exit 1
exit 0
