#!/usr/bin/env bash
# One device call's worth of GPU measurements: build + `ctest -L gpu` (scripts/gpu_check.sh), then the
# mapping benchmark (scripts/benchmark.sh --device cuda) as parallel streams, one per (variant, mode, dataset),
# at full training resolution, each stream's results copied into $OUT as they arrive (a call cut short keeps
# what finished). Used for the GPU tables in BENCHMARKS.md.
#   scripts/gpu_streams.sh PREFIX_DIR DATA_DIR
#     PREFIX_DIR  made by scripts/pack_gpu_prefix.sh (git-ignored, e.g. .devroot; name it in the device's carry)
#     DATA_DIR    a folder holding 7scenes-redkitchen-0000-0399 (e.g. frames 0-199 + camera-intrinsics.txt:
#                 ../shared does not travel to the device)
#   env: VARIANTS (default "tpd_cs_ed tpd_cs_edmean tpd_cs_edcap"), MODES ("gt slam"), DATASETS
#        ("sevenscenes synthetic"), RUNS (3), LIMIT (seconds from the start, 560), OUT (results folder, $OUT on
#        the device, else /tmp/geogs_gpu_streams), BUILD_DIR (build-gpu).
# Derived variants (written next to the shipped files for the run, removed afterwards):
#   <dataset>_tpd_cs_edmean.yaml   error_guided.residual_norm mean_rgb (sessions 1-4's ED residual)
#   <dataset>_tpd_cs_edcap.yaml    error_guided.max_spawn_per_step 5000 (the per-step cap the files used to set; the
#                                  shipped files follow the paper: no per-step cap)
set -uo pipefail
cd "$(dirname "$0")/.."
[[ $# -eq 2 ]] || { sed -n 2,17p "$0" >&2; exit 2; }
PREFIX=$1; DATA=$2
B=${BUILD_DIR:-build-gpu}; OUT=${OUT:-/tmp/geogs_gpu_streams}; mkdir -p "$OUT"
T0=$(date +%s)
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
bash scripts/gpu_check.sh "$PREFIX" "$B" > "$OUT/build.log" 2>&1
echo "gpu_check rc=$? after $(( $(date +%s) - T0 )) s"
grep -E "tests passed|tests failed|Failed|Passed" "$OUT/build.log" | tail -25
source "$(dirname "${BASH_SOURCE[0]}")/gpu_env.sh"  # LD_LIBRARY_PATH of the prefixes, full_res_mapper_files
restore() { git checkout -- cfg/gaussian_mapper/; rm -f cfg/gaussian_mapper/*_tpd_cs_edmean.yaml cfg/gaussian_mapper/*_tpd_cs_edcap.yaml; }
trap restore EXIT
for d in sevenscenes synthetic tum replica; do
  f=cfg/gaussian_mapper/${d}_tpd_cs_ed.yaml
  [[ -f $f ]] || continue
  sed 's/^  residual_norm: l1 .*/  residual_norm: mean_rgb/' "$f" > "cfg/gaussian_mapper/${d}_tpd_cs_edmean.yaml"
  sed 's/^  max_spawn_per_step: [0-9]*/  max_spawn_per_step: 5000/' "$f" > "cfg/gaussian_mapper/${d}_tpd_cs_edcap.yaml"
done
for f in cfg/gaussian_mapper/*.yaml; do sed -i 's/^\(  resolution_scale:\) *[0-9.]*/\1 1.0/' "$f"; done
stream() {  # name mode dataset variant
  OMP_NUM_THREADS=1 bash scripts/benchmark.sh --build-dir "$B" --device cuda --mode "$2" --shared "$DATA" \
    --datasets "$3" --variants "$4" --runs "${RUNS:-3}" --iters "" --out "/tmp/geogs_stream_$1" > "/tmp/geogs_stream_$1.log" 2>&1
}
for v in ${VARIANTS:-tpd_cs_ed tpd_cs_edmean tpd_cs_edcap}; do
  for m in ${MODES:-gt slam}; do
    for d in ${DATASETS:-sevenscenes synthetic}; do stream "${d}_${m}_$v" "$m" "$d" "$v" & done
  done
done
collect() { cat /tmp/geogs_stream_*/results.jsonl > "$OUT/all.jsonl" 2>/dev/null; }
while (( $(date +%s) - T0 < ${LIMIT:-560} )) && [[ -n "$(jobs -r)" ]]; do sleep 10; collect; done
collect
echo "after $(( $(date +%s) - T0 )) s: $(wc -l < "$OUT/all.jsonl") runs in $OUT/all.jsonl; still running: $(jobs -r | wc -l)"
# Tables: scripts/benchmark.sh --out DIR --tables-only with DIR/results.jsonl = a copy of all.jsonl (per mode).
