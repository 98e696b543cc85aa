#!/usr/bin/env bash
# One device call's worth of throughput measurements (mapping iterations per second in the real loop,
# tracking FPS), each run ALONE on the machine, results copied into $OUT as they arrive:
#   1. build + `ctest -L gpu` + bench_rasterizer           (scripts/gpu_check.sh)
#   2. sevenscenes_rgbd at full training resolution, mapping only (--gt-poses) and full SLAM, baseline, tpd_cs
#      and geo, fixed 100 it/kf (some also once with --profile: per-stage times); then replica_rgbd on a
#      generated 1200x680 room in Replica's layout and camera, mapping only; each run's summary.json /
#      mapper_stats.json give iterations, busy (training) seconds and wall seconds (busy and wall it/s)
#   3. bench_mapper_core --device cuda at 640x480 and 1200x680 (per-op times on a seeded scene), the viewer row
#   4. when nsys is on the machine: the CUDA API summary of one mapping-only run (host syncs and copies per
#      iteration: cudaStreamSynchronize / cudaMemcpy* counts divided by the run's iterations)
#   scripts/gpu_throughput.sh PREFIX_DIR DATA_DIR
#     PREFIX_DIR  made by scripts/pack_gpu_prefix.sh (git-ignored .devroot; name it in the device's carry)
#     DATA_DIR    a folder holding 7scenes-redkitchen-0000-0399 (frames 0-199 + camera-intrinsics.txt), e.g.
#                 bash scripts/pack_gpu_data.sh .gpudata [development|held-out] (frames 0-199, or 200-399
#                 renumbered from 0)
#                 (git-ignored; name .devroot and .gpudata in the device's carry: 27 + 14 MB)
#   env: OUT ($OUT on the device, else /tmp/geogs_gpu_throughput), BUILD_DIR (build-gpu), LIMIT (s, 570),
#        FRAMES (200), SKIP_BUILD=1 (reuse BUILD_DIR on a warm machine), QUALITY_CAP (it/s: then also
#        scripts/gpu_realtime_quality.sh with the time left, QUALITY_RUNS runs per cell), SKIP_BENCH=1 (no
#        bench_mapper_core / viewer rows), SKIP_NSYS=1 (no nsys run), ONLY ("name name ...": only these runs),
#        AB_WARMUP=N (N alternating rounds of geo with the CUDA warm-up on / off), CAPACITY=1 (the largest map that
#        trains on the card: bench_mapper_core --capacity; on a card above CAPACITY_GIB (78) also capped at
#        it; CAPACITY=capped: only that one), TARGETS / CTEST_REGEX
#        (passed to gpu_check.sh: build only these targets, run only the matching gpu tests), GSPLAT_SRC (a gsplat
#        source tree with glm: then, last, scripts/gsplat_side_by_side.py on bench_rasterizer's exported scenes;
#        made as: git -C <gsplat clone> archive HEAD gsplat | tar -x -C .gsplat, and its pinned glm commit's
#        glm/ folder under .gsplat/gsplat/cuda/csrc/third_party/glm/; 9 MB, git-ignored, named in the carry)
#   Everything lands in $OUT/results.tgz (the device returns few files), runs.jsonl beside it.
set -uo pipefail
cd "$(dirname "$0")/.."
[[ $# -eq 2 ]] || { sed -n 2,17p "$0" >&2; exit 2; }
PREFIX=$1; DATA=$(readlink -f "$2")
B=${BUILD_DIR:-build-gpu}; OUT=${OUT:-/tmp/geogs_gpu_throughput}; mkdir -p "$OUT"
T0=$(date +%s); LIMIT=${LIMIT:-570}; FRAMES=${FRAMES:-200}
left() { echo $(( LIMIT - ($(date +%s) - T0) )); }
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader; env -u OMP_NUM_THREADS nproc; grep -m1 "model name" /proc/cpuinfo; git rev-parse HEAD; date -u; } \
  > "$OUT/machine.txt" 2>&1
if [[ "${SKIP_BUILD:-0}" != 1 ]]; then
  TARGETS=${TARGETS:-} CTEST_REGEX=${CTEST_REGEX:-} bash scripts/gpu_check.sh "$PREFIX" "$B" > "$OUT/build.log" 2>&1
  echo "gpu_check rc=$? after $(( $(date +%s) - T0 )) s"
  grep -E "tests passed|tests failed|\*\*\*Failed|Failed  |bench_rasterizer|^\{" "$OUT/build.log" | tail -20
fi
source "$(dirname "${BASH_SOURCE[0]}")/gpu_env.sh"  # LD_LIBRARY_PATH of the prefixes, full_res_mapper_files
BIN=$B/bin
[[ -x $BIN/sevenscenes_rgbd || -x $BIN/bench_mapper_core ]] || { echo "no build in $B" >&2; exit 4; }

# Full-resolution copies of the shipped files (the shipped ones train at 1/4 for the CPU).
CFG=/tmp/geogs_cfg_full; full_res_mapper_files "$CFG"
SEQ=$DATA/7scenes-redkitchen-0000-0399
run() {  # name variant extra-args...
  local name=$1 variant=$2; shift 2
  [[ -z "${ONLY:-}" || " $ONLY " == *" $name "* ]] || return 0
  (( $(left) > 45 )) || { echo "skip $name (time)"; return; }
  local d=/tmp/geogs_run_$name; rm -rf "$d"
  # RUN_BIN / RUN_CAM / RUN_CFG / RUN_SEQ: another dataset's binary, camera file, mapper-file prefix, sequence.
  OMP_NUM_THREADS=1 timeout $(( $(left) - 20 )) "$BIN/${RUN_BIN:-sevenscenes_rgbd}" "${RUN_CAM:-cfg/orb_slam3/sevenscenes.yaml}" \
    "${RUN_CFG:-$CFG/sevenscenes_}$variant.yaml" "${RUN_SEQ:-$SEQ}" "$d" --device cuda --max-frames "$FRAMES" --quiet "$@" \
    > "$OUT/run_$name.log" 2>&1
  local rc=$?
  python3 - "$d" "$name" "$rc" >> "$OUT/runs.jsonl" <<'EOF'
import json, statistics, sys
d, name, rc = sys.argv[1], sys.argv[2], int(sys.argv[3])
row = {"name": name, "rc": rc}
for f, keys in (("summary.json", ("frames", "keyframes", "gaussians", "mapping_iterations", "tracking_fps",
                                  "wall_time_s", "peak_gpu_memory_bytes", "ate_rmse_m", "mapping_busy_seconds",
                                  "mapping_wall_seconds", "mapping_iterations_per_second")),
                ("mapper_stats.json", ("iterations", "training_seconds", "training_wall_seconds", "densify_steps",
                                       "gaussians", "warm_up_seconds", "profile"))):
    try:
        j = json.load(open(f"{d}/{f}"))
        for k in keys:
            row[(f.split('.')[0] + "." + k) if f.startswith("mapper") else k] = j.get(k)
    except Exception as e:
        row[f + "_error"] = str(e)
try:  # per-frame tracking seconds (ORB-SLAM3's TrackingTime.txt): the target is on the median
    t = [float(x) for x in open(f"{d}/TrackingTime.txt") if x.strip()]
    if t:
        med = statistics.median(t)
        row["tracking_ms_median"] = round(1e3 * med, 3)
        row["tracking_fps_median"] = round(1.0 / med, 1) if med > 0 else None
except OSError:
    pass
it, busy, wall = row.get("mapper_stats.iterations"), row.get("mapper_stats.training_seconds"), row.get("wall_time_s")
if it and busy: row["it_per_s_busy"] = round(it / busy, 1)
if it and wall: row["it_per_s_wall"] = round(it / wall, 1)
print(json.dumps(row))
EOF
  echo "$(tail -1 "$OUT/runs.jsonl")"
}
run gt_baseline baseline --gt-poses
run gt_baseline_profile baseline --gt-poses --profile
run slam_baseline baseline
run slam_tpd_cs tpd_cs
run slam_tpd_cs_profile tpd_cs --profile
run slam_tpd_cs_nomap tpd_cs --no-mapping
run gt_tpd_cs tpd_cs --gt-poses
run gt_geo geo --gt-poses
run gt_geo_profile geo --gt-poses --profile
run slam_geo geo
run slam_geo_profile geo --profile
# The CUDA warm-up (training.cuda_warm_up) on and off, alternating, AB_WARMUP rounds (0 = none): mapping only
# and full SLAM with geo, the same build.
for ((r = 1; r <= ${AB_WARMUP:-0}; ++r)); do
  ONLY= run "gt_geo_warm_$r" geo --gt-poses
  ONLY= run "gt_geo_nowarm_$r" geo --gt-poses --set training.cuda_warm_up=false
  ONLY= run "slam_geo_warm_$r" geo
  ONLY= run "slam_geo_nowarm_$r" geo --set training.cuda_warm_up=false
done
# Replica size (1200x680): no Replica frames travel to the device, so a generated room in Replica's layout with
# Replica's camera (fx = fy = 600, the shipped cfg/orb_slam3/replica.yaml), mapping only, the shipped files
# (already full resolution) on a fixed budget.
if [[ -z "${ONLY:-}" || "$ONLY" == *replica* ]] && (( $(left) > 100 )); then
  RSEQ=/tmp/geogs_replica_synth
  [[ -f $RSEQ/traj.txt ]] || timeout 90 "$BIN/generate_synthetic" --out "$RSEQ" --format replica --frames 200 \
    --width 1200 --height 680 --focal 600 --overwrite > "$OUT/generate_replica.log" 2>&1
  # Replica's files train on Photo-SLAM's continuous budget; with frames fed as fast as they load that is a
  # few hundred iterations: these rows train 100 it/kf, like the 7-Scenes rows.
  for v in baseline tpd_cs geo; do
    sed 's/^\(  budget:\) *[a-z_]*/\1 fixed_per_keyframe/' "cfg/gaussian_mapper/replica_$v.yaml" > "$CFG/replica_$v.yaml"
    RUN_BIN=replica_rgbd RUN_CAM=cfg/orb_slam3/replica.yaml RUN_CFG=$CFG/replica_ RUN_SEQ=$RSEQ \
      FRAMES=200 run "replica_gt_$v" "$v" --gt-poses
  done
fi

# Tracking alone on this host (tracking only, local mapping threaded): CPU time per frame and its stages, and
# the frame interval with and without the frame pipeline (twice each, alternating).
if [[ -z "${ONLY:-}" || " $ONLY " == *" tracking "* ]] && (( $(left) > 60 )); then
  # pipeline N: N frames read and ORB-extracted ahead on workers while the tracker runs (the drivers' default
  # on this host is 4); 0: each frame read and extracted in the tracking thread.
  for pl in 0 4 0 4; do
    OMP_NUM_THREADS=1 timeout 60 "$BIN/bench_tracking" \
      cfg/orb_slam3/sevenscenes.yaml sevenscenes "$SEQ" "/tmp/geogs_track_$pl" --max-frames "$FRAMES" --quiet \
      --pipeline "$pl" > "$OUT/tracking_pipeline_$pl.log" 2>&1
    echo "tracking (pipeline $pl): $(grep -E '^mean per frame|CPU time per frame|^frame interval' "$OUT/tracking_pipeline_$pl.log" | tr '\n' ' ')"
    tail -1 "$OUT/tracking_pipeline_$pl.log" | sed "s/^{/{\"name\":\"tracking_pipeline_$pl\",/" >> "$OUT/runs.jsonl"
  done
fi

# Per-op benches after the real runs (the throughput targets are about real runs); the 1M row only with time to spare.
for size in "640 480 200000" "1200 680 200000" "640 480 1000000"; do
  [[ "${SKIP_BENCH:-0}" == 1 ]] && break
  set -- $size
  (( $(left) > ($3 > 500000 ? 150 : 60) )) || break
  timeout 90 "$BIN/bench_mapper_core" --device cuda --width "$1" --height "$2" --gaussians "$3" --iters 30 \
    --warmup 5 > "$OUT/mapper_core_${1}x${2}_$3.txt" 2>&1
  echo "bench_mapper_core ${1}x${2} $3: $(tail -1 "$OUT/mapper_core_${1}x${2}_$3.txt" | cut -c1-400)"
done

# The live viewer's render path while training runs (target: <= 16 ms at 1280x720 on 1M Gaussians).
(( $(left) > 60 )) && [[ "${SKIP_BENCH:-0}" != 1 ]] && {
  timeout 120 "$BIN/bench_mapper_core" --device cuda --width 640 --height 480 --gaussians 1000000 --iters 30 \
    --warmup 5 --viewer 1280x720 > "$OUT/viewer_render_1280x720_1M.txt" 2>&1
  echo "viewer render 1280x720 1M: $(grep -E 'viewer:|training during' "$OUT/viewer_render_1280x720_1M.txt" | tr '\n' ' ')"
}

# The largest map that trains in the card's memory (one iteration + one worst-case density step per size; doubling
# from 1M, then bisecting): CAPACITY=1 runs it (~2 min on an H100), also with SKIP_BENCH=1.
if [[ "${CAPACITY:-0}" == 1 || "${CAPACITY:-0}" == capped ]] && (( $(left) > 150 )); then
  # On a card larger than an H100 the search also runs with the allocator capped at CAPACITY_GIB (78: the question
  # is asked of the H100's memory), so that an H200 answers it too; CAPACITY=capped skips the uncapped search there.
  TOTAL_MIB=$(nvidia-smi --query-gpu=memory.total --format=csv,noheader,nounits 2>/dev/null | head -1)
  GIB=${CAPACITY_GIB:-78}; LARGER=0
  [[ -n "$TOTAL_MIB" ]] && (( TOTAL_MIB > GIB * 1024 + 4096 )) && LARGER=1
  capacity_search() {  # name label [extra bench_mapper_core arguments]
    local name=$1 label=$2; shift 2
    timeout $(( $(left) - 20 )) "$BIN/bench_mapper_core" --device cuda --width 640 --height 480 \
      --gaussians 1000000 --capacity 400000000 "$@" > "$OUT/$name.txt" 2>&1
    echo "capacity 640x480$label: $(grep -c "Gaussians: " "$OUT/$name.txt") sizes; $(tail -1 "$OUT/$name.txt" | cut -c1-200)"
  }
  [[ "$CAPACITY" == 1 || $LARGER == 0 ]] && capacity_search mapper_capacity_640x480 ""
  (( LARGER == 1 )) && (( $(left) > 120 )) &&
    capacity_search "mapper_capacity_640x480_${GIB}gib" " capped at $GIB GiB" --memory-limit-gib "$GIB"
fi

if [[ "${SKIP_NSYS:-0}" != 1 ]] && command -v nsys >/dev/null && (( $(left) > 90 )); then
  OMP_NUM_THREADS=1 timeout $(( $(left) - 30 )) nsys profile -t cuda,osrt -s none --cpuctxsw=none \
    -o /tmp/geogs_nsys --force-overwrite true "$BIN/sevenscenes_rgbd" cfg/orb_slam3/sevenscenes.yaml \
    "$CFG/sevenscenes_baseline.yaml" "$SEQ" /tmp/geogs_run_nsys --device cuda --max-frames 80 --gt-poses --quiet \
    > "$OUT/nsys_run.log" 2>&1
  nsys stats -r cuda_api_sum,cuda_gpu_kern_sum -f csv -o "$OUT/nsys" /tmp/geogs_nsys.nsys-rep > "$OUT/nsys_stats.log" 2>&1
  cp /tmp/geogs_run_nsys/mapper_stats.json "$OUT/nsys_mapper_stats.json" 2>/dev/null
  echo "nsys: $(ls "$OUT" | grep nsys | tr '\n' ' ')"
else
  echo "nsys: not run ($(command -v nsys || echo 'not installed'))"
fi
# Optional: does the speed show up as quality (scripts/gpu_realtime_quality.sh, fast vs capped at QUALITY_CAP it/s)?
if [[ -n "${QUALITY_CAP:-}" ]] && (( $(left) > 100 )); then
  OUT=$OUT/quality LIMIT=$(( $(left) - 10 )) RUNS=${QUALITY_RUNS:-3} \
    bash scripts/gpu_realtime_quality.sh "$B" "$DATA" "$QUALITY_CAP" 2>&1 | grep -E "^quality|stop|^[a-z][a-z0-9.-]* +[0-9n]|variant"
fi
# Last, capped by the time left: gsplat's rasterizer on the bench's scenes and cameras, beside ours
# (GSPLAT_SRC: a gsplat tree with its glm submodule, e.g. the git-ignored .gsplat named in the carry).
if [[ -n "${GSPLAT_SRC:-}" && -d "${GSPLAT_SRC:-}/gsplat" ]] && (( $(left) > 150 )); then
  X=/tmp/geogs_gsplat_export; rm -rf "$X"; mkdir -p "$X"
  timeout 120 "$BIN/bench_rasterizer" --iters 50 --warmup 10 --cpu-iters 1 --export "$X" > "$OUT/gsplat_ours.txt" 2>&1
  echo "bench_rasterizer --export rc=$?: $(grep -c . "$X/rows.json" 2>/dev/null) rows file"
  GSPLAT_COMMIT=$(cat "$GSPLAT_SRC/SOURCE" 2>/dev/null) timeout $(( $(left) - 15 )) \
    python3 scripts/gsplat_side_by_side.py "$GSPLAT_SRC" "$X" > "$OUT/gsplat.txt" 2> "$OUT/gsplat.log"
  echo "gsplat side by side rc=$?"; tail -14 "$OUT/gsplat.txt"; tail -5 "$OUT/gsplat.log"
fi
# The device hands back only a few files: everything in one archive, the two summaries beside it.
tar -C "$OUT" -czf /tmp/geogs_results.tgz . && find "$OUT" -mindepth 1 -not -name runs.jsonl -not -name machine.txt \
  -not -name quality.jsonl -delete 2>/dev/null; mv /tmp/geogs_results.tgz "$OUT/results.tgz"
echo "done after $(( $(date +%s) - T0 )) s"
