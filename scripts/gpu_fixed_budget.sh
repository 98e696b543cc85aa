#!/usr/bin/env bash
# One device call: the paper's iteration-budget table (fixed iterations per keyframe) at FULL training resolution on
# the 7-Scenes frames, variant against variant: where along the budget does geometry-aware seeding stop paying?
# (The shipped 7-Scenes files train at a quarter size for the CPU; here scripts/benchmark.sh --training-scale 1.)
#   scripts/gpu_fixed_budget.sh PREFIX_DIR DATA_DIR
#     PREFIX_DIR  made by scripts/pack_gpu_prefix.sh (.devroot; name it in the device's carry)
#     DATA_DIR    a folder holding 7scenes-redkitchen-0000-0399: bash scripts/pack_gpu_data.sh .gpudata
#                 [development|held-out] (frames 0-199, or 200-399 renumbered from 0)
#   env: ITERS ("25 50 100 200"), VARIANTS ("baseline geo": any cfg/gaussian_mapper/sevenscenes_<v>.yaml, or one
#        derived from it by suffixes: -noed, -edfull, -cX, -fN, -abs, -knn, -notpd, -nopr, -pr: mapper_variants.sh), MODES
#        ("gt": mapping only from ground truth; "gt slam" both), RUNS (2), EVAL_STRIDE (4), LIMIT (s, 560),
#        SKIP_BUILD=1 (reuse BUILD_DIR on a warm machine), BUILD_DIR (build-gpu), OUT ($OUT on the device),
#        REPLAY ("LOG1 LOG2 ...": with MODES=slam, run k re-maps the k-th recorded SLAM run: benchmark.sh --replay),
#        EXTRA (more arguments of every run: benchmark.sh --extra, e.g. "--replay-poses ground-truth")
#   Per mode: $OUT/<mode>/results.jsonl (one row per run, appended as each ends: a call cut short keeps what
#   finished) and tables.md; the run folders (maps) are not kept.
set -uo pipefail
cd "$(dirname "$0")/.."
[[ $# -eq 2 ]] || { sed -n 2,13p "$0" >&2; exit 2; }
PREFIX=$1; DATA=$(readlink -f "$2")
B=${BUILD_DIR:-build-gpu}; OUT=${OUT:-/tmp/geogs_gpu_fixed_budget}; mkdir -p "$OUT"
T0=$(date +%s); LIMIT=${LIMIT:-560}
left() { echo $(( LIMIT - ($(date +%s) - T0) )); }
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader; env -u OMP_NUM_THREADS nproc; grep -m1 "model name" /proc/cpuinfo; git rev-parse HEAD; date -u; } \
  > "$OUT/machine.txt" 2>&1
if [[ "${SKIP_BUILD:-0}" != 1 ]]; then
  TARGETS="sevenscenes_rgbd evaluate_rendering tum_rgbd replica_rgbd" CTEST_REGEX=NoTestHasThisName \
    bash scripts/gpu_check.sh "$PREFIX" "$B" > "$OUT/build.log" 2>&1 || { echo "build failed"; tail -30 "$OUT/build.log"; exit 4; }
  echo "build done after $(( $(date +%s) - T0 )) s"
fi
source "$(dirname "${BASH_SOURCE[0]}")/gpu_env.sh"  # LD_LIBRARY_PATH of the prefixes
# Derived variants (geo-knn, ...) are made by benchmark.sh itself (scripts/mapper_variants.sh); an unknown one
# stops here rather than after the build.
CHECK_FILE=$(mktemp)
for v in ${VARIANTS:-baseline geo}; do derived_mapper_file "$v" "$CHECK_FILE" || exit 2; done
rm -f "$CHECK_FILE"
export OMP_NUM_THREADS=1
for mode in ${MODES:-gt}; do
  (( $(left) > 60 )) || { echo "skip $mode (time)"; continue; }
  timeout $(( $(left) - 15 )) bash scripts/benchmark.sh --build-dir "$B" --device cuda --shared "$DATA" \
    --datasets sevenscenes --variants "" --iter-variants "${VARIANTS:-baseline geo}" --iters "${ITERS:-25 50 100 200}" \
    --runs "${RUNS:-2}" --mode "$mode" --training-scale 1 --max-frames 200 --eval-stride "${EVAL_STRIDE:-4}" \
    ${REPLAY:+--replay "$REPLAY"} ${EXTRA:+--extra "$EXTRA"} \
    --out "$OUT/$mode" > "$OUT/$mode.log" 2>&1
  echo "$mode rc=$? after $(( $(date +%s) - T0 )) s"
  python3 - "$OUT/$mode/results.jsonl" <<'PY'
import json, statistics as st, sys
cells = {}
for line in open(sys.argv[1]):
    r = json.loads(line)
    cells.setdefault((r["iters"], r["variant"]), []).append(r)
print(f"{'it/kf':>5} {'variant':10} runs {'PSNR per run':28} {'PSNR':>16} {'SSIM':>7} {'Gaussians':>10}")
for (it, v), rs in sorted(cells.items(), key=lambda kv: (kv[0][0] or 0, kv[0][1])):
    p = [x["eval"]["psnr"] for x in rs]
    sd = f"{st.stdev(p):.3f}" if len(p) > 1 else "-"
    print(f"{it or '-':>5} {v:10} {len(rs):>4} {', '.join(f'{x:.3f}' for x in p):28} {st.mean(p):>8.3f} +- {sd:>5} "
          f"{st.mean(x['eval']['ssim'] for x in rs):>7.4f} {st.mean(x['summary']['gaussians'] for x in rs):>10.0f}")
print(json.dumps({"bench": "gpu_fixed_budget", "cells": [{"iters": it, "variant": v, "psnr": [x["eval"]["psnr"] for x in rs],
      "ssim": [x["eval"]["ssim"] for x in rs]} for (it, v), rs in sorted(cells.items(), key=lambda kv: (kv[0][0] or 0, kv[0][1]))]}))
PY
  rm -rf "$OUT/$mode/runs" "$OUT/$mode/data"
done
echo "done after $(( $(date +%s) - T0 )) s"
