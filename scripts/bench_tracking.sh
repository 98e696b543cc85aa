#!/usr/bin/env bash
# Tracking-only benchmarks (results go to BENCHMARKS.md, section "Tracking").
#   scripts/bench_tracking.sh                 # BUILD_DIR=build, OUT=/tmp/geogs_bench_tracking,
#                                             # SEVEN_THREADED_RUNS=3
# Runs: 7-Scenes redkitchen (shared 400 frames) threaded and deterministic; synthetic sequences from
# build/bin/generate_synthetic driven by the shared TUM trajectories (fr1_desk, fr1_xyz, fr1_room, fr2_xyz) and a
# closed loop (with and without loop closing); a generated rolling-shutter sequence (30 ms) tracked with and without
# compensation, and 7-Scenes without its compensation. Relocalisation on the real frames: 7-Scenes with a covered lens
# (--blank-frames A:B, 1 s and 3.3 s; deterministic), JSON reloc_frame = first frame tracked again. Each run prints a table and a final JSON line; this script collects the JSON.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
OUT=${OUT:-/tmp/geogs_bench_tracking}
DATA=${DATA:-$(cd .. && pwd)/shared/data}
SEVEN_THREADED_RUNS=${SEVEN_THREADED_RUNS:-3}
BIN="$BUILD_DIR/bin"
mkdir -p "$OUT"
if [[ ! -x "$BIN/bench_tracking" ]]; then
  echo "missing $BIN/bench_tracking: cmake --build $BUILD_DIR --target bench_tracking generate_synthetic" >&2
  exit 1
fi
: > "$OUT/results.jsonl"
run() {  # name, then bench_tracking arguments
  local name=$1
  shift
  echo "== $name"
  "$BIN/bench_tracking" "$@" --quiet | tee "$OUT/$name.log" | tail -4
  tail -1 "$OUT/$name.log" | sed "s/^{/{\"run\":\"$name\",/" >> "$OUT/results.jsonl"
}

SEVEN="$DATA/7scenes-redkitchen-0000-0399"
if [[ -d "$SEVEN" ]]; then
  # Threaded runs differ with thread timing (which keyframes local BA sees): repeat them.
  for r in $(seq 1 "$SEVEN_THREADED_RUNS"); do
    run "7scenes_threaded_$r" cfg/orb_slam3/sevenscenes.yaml sevenscenes "$SEVEN" "$OUT/7scenes_threaded_$r"
  done
  run 7scenes_deterministic cfg/orb_slam3/sevenscenes.yaml sevenscenes "$SEVEN" "$OUT/7scenes_det" --deterministic
  # The same without the rolling-shutter compensation (sevenscenes.yaml's Camera1.RollingShutterReadout), side by side.
  run 7scenes_global_shutter_deterministic cfg/orb_slam3/sevenscenes.yaml sevenscenes "$SEVEN" "$OUT/7scenes_gs_det" \
    --deterministic --rolling-shutter 0
  for gap in 150:180 200:230 300:330 100:200; do
    run "7scenes_covered_${gap/:/_}" cfg/orb_slam3/sevenscenes.yaml sevenscenes "$SEVEN" "$OUT/7scenes_covered" \
      --deterministic --blank-frames "$gap"
  done
else
  echo "skipping 7-Scenes: $SEVEN not found"
fi

if [[ -x "$BIN/generate_synthetic" ]]; then
  # Sequences driven by the shared TUM trajectories (a repeated timestamp in freiburg2_xyz keeps its last line,
  # as in TUM's tools).
  for spec in fr1_desk:1:freiburg1_desk fr1_xyz:3:freiburg1_xyz fr1_room:4:freiburg1_room fr2_xyz:5:freiburg2_xyz; do
    IFS=: read -r name seed traj <<< "$spec"
    dir="$OUT/syn_$name"
    [[ -f "$dir/groundtruth.txt" ]] || "$BIN/generate_synthetic" --out "$dir" --format tum --frames 300 \
      --width 640 --height 480 --seed "$seed" --trajectory "$DATA/trajectories/$traj-groundtruth.txt" > /dev/null
    run "syn_${name}_threaded" cfg/orb_slam3/synthetic.yaml tum "$dir" "$OUT/${name}_threaded"
    run "syn_${name}_deterministic" cfg/orb_slam3/synthetic.yaml tum "$dir" "$OUT/${name}_det" --deterministic
  done
  # A rolling-shutter camera (30 ms readout) on the fr1_desk path, tracked as global-shutter and compensated.
  RS="$OUT/syn_fr1_desk_rs30"
  [[ -f "$RS/groundtruth.txt" ]] || "$BIN/generate_synthetic" --out "$RS" --format tum --frames 300 --width 640 \
    --height 480 --seed 1 --trajectory "$DATA/trajectories/freiburg1_desk-groundtruth.txt" --rolling-shutter 0.03 > /dev/null
  run syn_fr1_desk_rs30_as_global_shutter cfg/orb_slam3/synthetic.yaml tum "$RS" "$OUT/rs30_gs" --deterministic
  run syn_fr1_desk_rs30_compensated cfg/orb_slam3/synthetic.yaml tum "$RS" "$OUT/rs30_rs" --deterministic \
    --rolling-shutter 0.03
  LOOP="$OUT/syn_loop"
  [[ -f "$LOOP/groundtruth.txt" ]] || "$BIN/generate_synthetic" --out "$LOOP" --format tum --frames 360 \
    --width 640 --height 480 --seed 2 --motion loop > /dev/null
  run syn_loop_closing cfg/orb_slam3/synthetic.yaml tum "$LOOP" "$OUT/loop_on" --deterministic
  run syn_loop_no_closing cfg/orb_slam3/synthetic.yaml tum "$LOOP" "$OUT/loop_off" --deterministic --no-loop
else
  echo "skipping synthetic sequences: $BIN/generate_synthetic not built"
fi
echo
echo "JSON lines: $OUT/results.jsonl"
cat "$OUT/results.jsonl"
