#!/usr/bin/env bash
# Does mapping speed show up as map quality? Full SLAM on the 7-Scenes frames in --realtime mode (frames fed
# at 30 Hz) with Photo-SLAM's continuous schedule (train while keyframes arrive, then its short tail), at full
# training resolution on the GPU: the mapper as it is ("fast") against the same mapper capped at a slower
# rate (training.max_iterations_per_second = CAP, "throttled", e.g. the it/s an earlier commit reached).
# RUNS runs per cell, each variant; evaluate_rendering's PSNR / SSIM per run; one JSON line per run in
# $OUT/quality.jsonl and a table (mean +- std per cell) at the end.
#   scripts/gpu_realtime_quality.sh BUILD_DIR DATA_DIR CAP
#     BUILD_DIR  a CUDA build (scripts/gpu_check.sh or gpu_throughput.sh made it in this device call)
#     DATA_DIR   a folder holding 7scenes-redkitchen-0000-0399 (see gpu_throughput.sh)
#     CAP        iterations per second of the throttled cells
#   env: OUT (/tmp/geogs_gpu_quality), LIMIT (s, 560), RUNS (3), FRAMES (200), VARIANTS ("baseline geo"; or a
#        file derived from a shipped one, e.g. geo-noed, geo-c0.95, geo-knn-noed: mapper_variants.sh's
#        derived_mapper_file), EVAL_STRIDE (5),
#        CAPS ("0 CAP": the caps of the cells; CAPS=0 runs only the uncapped ones), QUALITY_MODE (slam: full
#        SLAM; gt: mapping only from ground-truth poses, --gt-poses, the same schedule)
set -uo pipefail
cd "$(dirname "$0")/.."
[[ $# -eq 3 ]] || { sed -n 2,14p "$0" >&2; exit 2; }
B=$1; DATA=$(readlink -f "$2"); CAP=$3
OUT=${OUT:-/tmp/geogs_gpu_quality}; mkdir -p "$OUT"
T0=$(date +%s); LIMIT=${LIMIT:-560}; RUNS=${RUNS:-3}; FRAMES=${FRAMES:-200}
VARIANTS=${VARIANTS:-baseline geo}; EVAL_STRIDE=${EVAL_STRIDE:-5}; CAPS=${CAPS:-0 $CAP}
left() { echo $(( LIMIT - ($(date +%s) - T0) )); }
MODE_ARGS=(); case ${QUALITY_MODE:-slam} in slam) ;; gt) MODE_ARGS=(--gt-poses) ;;
  *) echo "QUALITY_MODE must be slam or gt, got '$QUALITY_MODE'" >&2; exit 2 ;; esac
source "$(dirname "${BASH_SOURCE[0]}")/gpu_env.sh"  # LD_LIBRARY_PATH of the prefixes, full_res_mapper_files
BIN=$B/bin; SEQ=$DATA/7scenes-redkitchen-0000-0399
[[ -x $BIN/sevenscenes_rgbd ]] || { echo "no build in $B" >&2; exit 4; }
# A build made for other targets (gpu_check.sh with TARGETS) may lack the evaluator: build it here (~40 s).
[[ -x $BIN/evaluate_rendering ]] || cmake --build "$B" --target evaluate_rendering > "$OUT/build_evaluate.log" 2>&1 ||
  { tail -20 "$OUT/build_evaluate.log" >&2; exit 4; }

CFG=/tmp/geogs_cfg_quality; mkdir -p "$CFG"
for v in $VARIANTS; do
  derived_mapper_file "$v" "$CFG/${v}_base.yaml" || exit 2  # a shipped file or one derived from it (mapper_variants.sh)
  for cap in $CAPS; do
    sed -e 's/^\(  resolution_scale:\) *[0-9.]*/\1 1.0/' -e 's/^\(  budget:\) *[a-z_]*/\1 continuous/' \
        -e "s/^\(  max_iterations_per_second:\) *[0-9.]*/\1 $cap/" "$CFG/${v}_base.yaml" > "$CFG/${v}_cap$cap.yaml"
    grep -q "max_iterations_per_second: $cap" "$CFG/${v}_cap$cap.yaml" || { echo "cap key missing in $v" >&2; exit 5; }
  done
done

# Interleaved (run r of every cell before run r + 1), so that a time-out leaves whole rounds.
for ((r = 1; r <= RUNS; ++r)); do
  for v in $VARIANTS; do
    for cap in $CAPS; do
      (( $(left) > 40 )) || { echo "stop: time"; break 3; }
      d=/tmp/geogs_quality_${v}_cap${cap}_$r; rm -rf "$d"
      OMP_NUM_THREADS=1 timeout $(( $(left) - 25 )) "$BIN/sevenscenes_rgbd" cfg/orb_slam3/sevenscenes.yaml \
        "$CFG/${v}_cap$cap.yaml" "$SEQ" "$d" --device cuda --max-frames "$FRAMES" --realtime --quiet "${MODE_ARGS[@]}" \
        > "$d.log" 2>&1
      rc=$?
      timeout $(( $(left) - 10 )) "$BIN/evaluate_rendering" "$d" "$SEQ" --device cuda --stride "$EVAL_STRIDE" \
        > "$d.eval.log" 2>&1
      python3 - "$d" "$v" "$cap" "$r" "$rc" >> "$OUT/quality.jsonl" <<'EOF'
import json, os, sys
d, v, cap, r, rc = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
row = {"variant": v, "cap": cap, "run": r, "rc": rc, "mode": os.environ.get("QUALITY_MODE", "slam")}
try:
    s = json.load(open(f"{d}/summary.json"))
    for k in ("keyframes", "gaussians", "mapping_iterations", "ate_rmse_m", "mapping_busy_seconds",
              "mapping_wall_seconds", "tracking_fps", "wall_time_s"):
        row[k] = s.get(k)
except Exception as e:
    row["summary_error"] = str(e)
try:
    last = [l for l in open(f"{d}.eval.log") if l.startswith("{")][-1]
    e = json.loads(last)
    for k in ("psnr", "ssim", "frames", "psnr_valid_depth", "psnr_invalid_depth"):
        row[k] = e.get(k)
except Exception as e:
    row["eval_error"] = str(e)
print(json.dumps(row))
EOF
      echo "quality: $(tail -1 "$OUT/quality.jsonl")"
    done
  done
done

python3 - "$OUT/quality.jsonl" <<'EOF' | tee "$OUT/quality_table.txt"
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
cells = {}
for r in rows:
    if r.get("psnr") is not None:
        cells.setdefault((r["variant"], r["cap"]), []).append(r)
def ms(xs):
    xs = [x for x in xs if x is not None]
    if not xs: return "n/a"
    return f"{statistics.mean(xs):.3f}" + (f" +- {statistics.stdev(xs):.3f}" if len(xs) > 1 else "")
print(f"{'variant':10} {'cap it/s':>9} {'runs':>4} {'PSNR':>16} {'SSIM':>16} {'iterations':>18} {'ATE m':>18}")
for (v, cap), rs in sorted(cells.items()):
    print(f"{v:10} {('none' if cap == 0 else int(cap)):>9} {len(rs):>4} {ms([r['psnr'] for r in rs]):>16} "
          f"{ms([r['ssim'] for r in rs]):>16} {ms([r.get('mapping_iterations') for r in rs]):>18} "
          f"{ms([r.get('ate_rmse_m') for r in rs]):>18}")
print(json.dumps({"bench": "gpu_realtime_quality", "cells": [
    {"variant": v, "cap": cap, "runs": len(rs), "psnr": [r["psnr"] for r in rs],
     "iterations": [r.get("mapping_iterations") for r in rs]} for (v, cap), rs in sorted(cells.items())]}))
EOF
echo "quality done after $(( $(date +%s) - T0 )) s"
