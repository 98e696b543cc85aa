#!/usr/bin/env bash
# One device call: what separates mapping only from full SLAM for the mapper, one factor at a time, at full training
# resolution (BENCHMARKS.md, session 25). Records RECORDS full-SLAM runs here first (tracking on the host's CPU cores,
# a 1-iteration mapper: the record does not depend on the mapper), then re-maps each with every variant in every
# cell of the ladder; run k of a cell replays record k, so the variants of a cell map the same tracking.
#   scripts/gpu_replay_ladder.sh PREFIX_DIR DATA_DIR
#     PREFIX_DIR  made by scripts/pack_gpu_prefix.sh (.devroot; name it in the device's carry)
#     DATA_DIR    a folder holding 7scenes-redkitchen-0000-0399 (scripts/pack_gpu_data.sh .gpudata [development|held-out])
#   env: CELLS ("recorded final seeds gt gt+seeds even"):
#          recorded  the tracker's poses (refined as the run went), keyframes and map points
#          final     the same keyframes and points at the poses the run ended with (--replay-poses final)
#          seeds     mapping only's map-point rule on the tracker's keyframes (--replay-seeds mapping-only)
#          gt        the ground truth's poses on the tracker's keyframes and points (--replay-poses ground-truth)
#          gt+seeds  both
#          even      mapping only proper at the run's end poses: every 10th frame a keyframe (--gt-poses --poses)
#        VARIANTS ("baseline geo"; or derived ones, scripts/mapper_variants.sh), ITERS (100: fixed it/kf), RECORDS (3),
#        FRAMES (200), EVAL_STRIDE (4), LIMIT (s, 560), DEVICE (cuda; cpu for a smoke test), SKIP_BUILD=1 (reuse
#        BUILD_DIR), BUILD_DIR (build-gpu), OUT ($OUT on the device)
#   Output: $OUT/ladder.jsonl (one row per run, appended as each ends: a call cut short keeps what finished),
#   $OUT/per_frame/<cell>/<variant>_run<k>.csv (evaluate_rendering's per-frame scores), a table at the end.
set -uo pipefail
cd "$(dirname "$0")/.."
[[ $# -eq 2 ]] || { sed -n 2,22p "$0" >&2; exit 2; }
PREFIX=$1; DATA=$(readlink -f "$2")
B=${BUILD_DIR:-build-gpu}; OUT=${OUT:-/tmp/geogs_gpu_replay_ladder}; mkdir -p "$OUT/per_frame"
T0=$(date +%s); LIMIT=${LIMIT:-560}; DEVICE=${DEVICE:-cuda}
CELLS=${CELLS:-recorded final seeds gt gt+seeds even}; VARIANTS=${VARIANTS:-baseline geo}
ITERS=${ITERS:-100}; RECORDS=${RECORDS:-3}; FRAMES=${FRAMES:-200}; EVAL_STRIDE=${EVAL_STRIDE:-4}
left() { echo $(( LIMIT - ($(date +%s) - T0) )); }
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader; env -u OMP_NUM_THREADS nproc; grep -m1 "model name" /proc/cpuinfo; git rev-parse HEAD; date -u; } \
  > "$OUT/machine.txt" 2>&1
if [[ "$DEVICE" == cuda && "${SKIP_BUILD:-0}" != 1 ]]; then
  TARGETS="sevenscenes_rgbd evaluate_rendering" CTEST_REGEX=NoTestHasThisName \
    bash scripts/gpu_check.sh "$PREFIX" "$B" > "$OUT/build.log" 2>&1 || { echo "build failed"; tail -30 "$OUT/build.log"; exit 4; }
  echo "build done after $(( $(date +%s) - T0 )) s"
fi
[[ "$DEVICE" == cuda ]] && source "$(dirname "${BASH_SOURCE[0]}")/gpu_env.sh"  # LD_LIBRARY_PATH of the prefixes
source "$(dirname "${BASH_SOURCE[0]}")/mapper_variants.sh"
BIN=$B/bin; SEQ=$DATA/7scenes-redkitchen-0000-0399; CAM=cfg/orb_slam3/sevenscenes.yaml
for b in sevenscenes_rgbd evaluate_rendering; do [[ -x $BIN/$b ]] || { echo "no $BIN/$b" >&2; exit 4; }; done
WORK=/tmp/geogs_replay_ladder; rm -rf "$WORK"; mkdir -p "$WORK/cfg"
for v in $VARIANTS; do
  derived_mapper_file "$v" "$WORK/cfg/$v.base.yaml" || exit 2
  sed 's/^\(  resolution_scale:\) *[0-9.]*/\1 1.0/' "$WORK/cfg/$v.base.yaml" > "$WORK/cfg/$v.yaml"
done
export OMP_NUM_THREADS=1

# The records: non-deterministic full SLAM, as the protocol's runs are.
for ((k = 1; k <= RECORDS; ++k)); do
  "$BIN/sevenscenes_rgbd" "$CAM" cfg/gaussian_mapper/sevenscenes_baseline.yaml "$SEQ" "$WORK/rec$k" --record-keyframes \
    --iterations-per-keyframe 1 --max-frames "$FRAMES" --quiet > "$WORK/rec$k.log" 2>&1 || { echo "record $k failed"; tail -5 "$WORK/rec$k.log"; exit 5; }
  cp "$WORK/rec$k/keyframes.log" "$OUT/record$k.log" 2>/dev/null || true
  echo "record $k: $(python3 -c "import json;s=json.load(open('$WORK/rec$k/summary.json'));print(s['keyframes'], 'keyframes, ATE', round(s['ate_rmse_m']*100, 2), 'cm')")"
done

cell_args() {  # the run's arguments for cell $1, record $2
  local rec="$WORK/rec$2"
  case $1 in
    recorded) echo "--replay-keyframes $rec/keyframes.log" ;;
    final) echo "--replay-keyframes $rec/keyframes.log --replay-poses final" ;;
    seeds) echo "--replay-keyframes $rec/keyframes.log --replay-seeds mapping-only" ;;
    gt) echo "--replay-keyframes $rec/keyframes.log --replay-poses ground-truth" ;;
    gt+seeds) echo "--replay-keyframes $rec/keyframes.log --replay-poses ground-truth --replay-seeds mapping-only" ;;
    even) echo "--gt-poses --poses $rec/CameraTrajectory_TUM.txt" ;;
    *) return 1 ;;
  esac
}
for c in $CELLS; do cell_args "$c" 1 > /dev/null || { echo "unknown cell '$c'" >&2; exit 2; }; done

# Cell by cell, record k of every variant before record k + 1: a time-out leaves whole pairs.
for c in $CELLS; do
  mkdir -p "$OUT/per_frame/$c"
  for ((k = 1; k <= RECORDS; ++k)); do
    for v in $VARIANTS; do
      (( $(left) > 40 )) || { echo "stop: time"; break 3; }
      d="$WORK/run_${c}_${v}_$k"
      # shellcheck disable=SC2046
      timeout $(( $(left) - 25 )) "$BIN/sevenscenes_rgbd" "$CAM" "$WORK/cfg/$v.yaml" "$SEQ" "$d" --device "$DEVICE" \
        --max-frames "$FRAMES" --iterations-per-keyframe "$ITERS" --quiet $(cell_args "$c" "$k") > "$d.log" 2>&1
      rc=$?
      timeout $(( $(left) - 10 )) "$BIN/evaluate_rendering" "$d" "$SEQ" --device "$DEVICE" --stride "$EVAL_STRIDE" \
        --strips 0 > "$d.eval.log" 2>&1
      cp "$d/eval/per_frame.csv" "$OUT/per_frame/$c/${v}_run$k.csv" 2>/dev/null
      python3 - "$d" "$c" "$v" "$k" "$rc" >> "$OUT/ladder.jsonl" <<'EOF'
import json, sys
d, cell, v, k, rc = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
row = {"cell": cell, "variant": v, "record": k, "rc": rc}
try:
    s = json.load(open(f"{d}/summary.json"))
    st = json.load(open(f"{d}/mapper_stats.json"))
    row.update({x: s.get(x) for x in ("keyframes", "gaussians", "mapping_iterations", "ate_rmse_m")})
    row.update({x: st.get(x) for x in ("map_point_seeds", "depth_seeds", "ed_spawned")})
except Exception as e:
    row["summary_error"] = str(e)
try:
    e = json.loads([l for l in open(f"{d}.eval.log") if l.startswith("{")][-1])
    row.update({x: e.get(x) for x in ("psnr", "ssim", "frames")})
except Exception as e:
    row["eval_error"] = str(e)
print(json.dumps(row))
EOF
      echo "ladder: $(tail -1 "$OUT/ladder.jsonl")"
      rm -rf "$d"
    done
  done
done

python3 - "$OUT/ladder.jsonl" <<'EOF'
import json, statistics as st, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
cells = {}
for r in rows:
    if r.get("psnr") is not None: cells.setdefault((r["cell"], r["variant"]), []).append(r)
print(f"{'cell':9} {'variant':10} runs {'PSNR per record':26} {'PSNR':>16} {'SSIM':>7} {'Gaussians':>9}")
for (c, v), rs in cells.items():
    p = [x["psnr"] for x in rs]
    sd = f"{st.stdev(p):.3f}" if len(p) > 1 else "-"
    print(f"{c:9} {v:10} {len(rs):>4} {', '.join(f'{x:.3f}' for x in p):26} {st.mean(p):>8.3f} +- {sd:>5} "
          f"{st.mean(x['ssim'] for x in rs):>7.4f} {st.mean(x['gaussians'] for x in rs):>9.0f}")
print(json.dumps({"bench": "gpu_replay_ladder", "cells": [{"cell": c, "variant": v, "psnr": [x["psnr"] for x in rs],
                  "ssim": [x["ssim"] for x in rs]} for (c, v), rs in cells.items()]}))
EOF
echo "done after $(( $(date +%s) - T0 )) s"
