#!/usr/bin/env bash
# The paper's tables, reproducible: scenes x {baseline, +TPD+CS, +TPD+CS+ED} x N runs on
# whatever datasets are present, then Markdown tables in the shape of the paper's:
#   1. rendering quality (PSNR / SSIM / LPIPS on the full estimated trajectory) and tracking FPS per
#      scene, mean +- std over runs                                  (paper Table "render_efficiency")
#   2. ATE RMSE per scene, mean +- std                               (paper Table "tracking")
#   3. ablation averages per dataset                                 (paper Table "render_ablation")
#   4. iteration budget 50/100/200/300 per keyframe, baseline vs +TPD+CS, with Gaussian counts
#                                                                    (paper Table "iter_ablation")
#
# Datasets, each used when present:
#   synthetic    generated on the fly by build/bin/generate_synthetic (two rooms: hand-held, loop)
#   sevenscenes  ../shared/data/7scenes-redkitchen-0000-0399 (or --shared DIR)
#   tum          <data-dir>/tum/rgbd_dataset_freiburg{1_desk,2_xyz,3_long_office_household}
#   replica      <data-dir>/replica/{office0..office4,room0..room2}   (scripts/download_*.sh fetch them)
#
# Usage: scripts/benchmark.sh [--build-dir build] [--out DIR] [--data-dir DIR] [--shared DIR] [--runs 3]
#          [--device cpu|cuda] [--mode slam|gt] [--datasets synthetic,sevenscenes,tum,replica]
#          [--max-frames N] [--iters "50 100 200 300"] [--iter-scenes "a b"] [--iter-runs N]
#          [--variants "baseline tpd_cs tpd_cs_ed geo"] [--scenes "synthetic_loop 7s_redkitchen"]
#          (a variant that is no shipped file may be one derived from one by suffixes, e.g. geo-knn or geo-c0.4665:
#          scripts/mapper_variants.sh; written under <out>/cfg/derived/)
#          [--synthetic-frames N] [--synthetic-size WxH] [--deterministic] [--extra "ARGS"] [--eval-stride S]
#          [--budget continuous|fixed]   (main tables only; continuous: Photo-SLAM's schedule, the paper's main
#          tables: train while frames arrive at their recorded rate (--realtime); the shipped files'
#          training.budget is replaced in a copy under <out>/cfg. The iteration table stays fixed budgets.)
#          [--training-scale 1|0.5|0.25]   (training.resolution_scale replaced in that copy: e.g. 1 for the
#          paper's full-size training on a GPU, where the shipped 7-Scenes / TUM files train at 0.25 for the CPU)
#          [--eval-scale 1|0.5|0.25]   (evaluate_rendering --resolution-scale: 1, the protocol, scores at the
#          sensor's size; 0.25 against the frames box-downsampled as the quarter-size training targets)
#          [--iter-variants "baseline tpd_cs"]   (the iteration table's variants; default the paper's pair)
#          [--tables-only]   (re-aggregate <out>/results.jsonl into tables.md without running)
#          [--replay "LOG1 LOG2 ..."]   (mode slam: run k maps the k-th record, cyclically, with
#          --replay-keyframes: keyframes.log files of SLAM runs made with --record-keyframes, on the one scene
#          they were recorded on; every variant re-maps the same tracking, so the variants differ by the mapper only)
#   --mode gt runs mapping only from ground-truth poses (--gt-poses): mapping measured without
#   tracking noise. Results: <out>/results.jsonl (one JSON per run), <out>/tables.md, run folders
#   under <out>/runs/. The last stdout line is a JSON object (runs, failures, tables path).
# Each run is `<binary> <camera.yaml> <mapper.yaml> <sequence> <run_dir> --quiet [...]` followed by
# `evaluate_rendering <run_dir> <sequence>`; a failing run is recorded as failed and the rest go on.
set -uo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
source "$ROOT/scripts/mapper_variants.sh"  # derived_mapper_file
BUILD_DIR="$ROOT/build"
OUT=""
DATA_DIR="${GEOGS_DATA_DIR:-$ROOT/data}"
SHARED="$ROOT/../shared/data"
RUNS=3
DEVICE=cpu
MODE=slam
DATASETS="synthetic,sevenscenes,tum,replica"
MAX_FRAMES=""
ITERS="50 100 200 300"
ITER_SCENES=""
ITER_RUNS=""
VARIANTS="baseline tpd_cs tpd_cs_ed geo"
SCENE_FILTER=""
SYN_FRAMES=300
SYN_SIZE="640x480"
DETERMINISTIC=""
EXTRA=""
BUDGET=""
EVAL_STRIDE=1
TRAINING_SCALE=""
EVAL_SCALE=1
ITER_VARIANTS="baseline tpd_cs"
TABLES_ONLY=""
REPLAY=""

usage() { sed -n '2,30p' "$0" | sed 's/^# \{0,1\}//'; }
while (($#)); do
  case "$1" in
    --build-dir) BUILD_DIR="$(cd "$2" && pwd)"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --data-dir) DATA_DIR="$2"; shift 2 ;;
    --shared) SHARED="$2"; shift 2 ;;
    --runs) RUNS="$2"; shift 2 ;;
    --device) DEVICE="$2"; shift 2 ;;
    --mode) MODE="$2"; shift 2 ;;
    --datasets) DATASETS="$2"; shift 2 ;;
    --max-frames) MAX_FRAMES="$2"; shift 2 ;;
    --iters) ITERS="$2"; shift 2 ;;
    --iter-scenes) ITER_SCENES="$2"; shift 2 ;;
    --iter-runs) ITER_RUNS="$2"; shift 2 ;;
    --variants) VARIANTS="$2"; shift 2 ;;
    --scenes) SCENE_FILTER="$2"; shift 2 ;;
    --synthetic-frames) SYN_FRAMES="$2"; shift 2 ;;
    --synthetic-size) SYN_SIZE="$2"; shift 2 ;;
    --deterministic) DETERMINISTIC="--deterministic"; shift ;;
    --extra) EXTRA="$2"; shift 2 ;;
    --budget) BUDGET="$2"; shift 2 ;;
    --eval-stride) EVAL_STRIDE="$2"; shift 2 ;;
    --training-scale) TRAINING_SCALE="$2"; shift 2 ;;
    --eval-scale) EVAL_SCALE="$2"; shift 2 ;;
    --iter-variants) ITER_VARIANTS="$2"; shift 2 ;;
    --tables-only) TABLES_ONLY=1; shift ;;
    --replay) REPLAY="$2"; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "benchmark.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ -z "$BUDGET" || "$BUDGET" == continuous || "$BUDGET" == fixed ]] ||
  { echo "benchmark.sh: --budget must be continuous or fixed, got '$BUDGET'" >&2; exit 2; }
[[ "$MODE" == slam || "$MODE" == gt ]] || { echo "benchmark.sh: --mode must be slam or gt, got '$MODE'" >&2; exit 2; }
# shellcheck disable=SC2206
REPLAY_LOGS=($REPLAY)
if ((${#REPLAY_LOGS[@]})); then
  [[ "$MODE" == slam ]] || { echo "benchmark.sh: --replay needs --mode slam (it replays SLAM runs), got '$MODE'" >&2; exit 2; }
  for f in "${REPLAY_LOGS[@]}"; do
    [[ -f "$f" ]] || { echo "benchmark.sh: --replay: $f: no such file" >&2; exit 2; }
  done
fi
[[ "$DEVICE" == cpu || "$DEVICE" == cuda ]] || { echo "benchmark.sh: --device must be cpu or cuda, got '$DEVICE'" >&2; exit 2; }
[[ -z "$TRAINING_SCALE" || "$TRAINING_SCALE" =~ ^(1|1\.0|0\.5|0\.25)$ ]] ||
  { echo "benchmark.sh: --training-scale must be 1, 0.5 or 0.25, got '$TRAINING_SCALE'" >&2; exit 2; }
[[ "$EVAL_SCALE" =~ ^(1|1\.0|0\.5|0\.25)$ ]] ||
  { echo "benchmark.sh: --eval-scale must be 1, 0.5 or 0.25, got '$EVAL_SCALE'" >&2; exit 2; }
[[ "$RUNS" =~ ^[1-9][0-9]*$ ]] || { echo "benchmark.sh: --runs must be a positive integer, got '$RUNS'" >&2; exit 2; }
[[ "$SYN_SIZE" =~ ^[0-9]+x[0-9]+$ ]] || { echo "benchmark.sh: --synthetic-size must be WxH, got '$SYN_SIZE'" >&2; exit 2; }
BIN="$BUILD_DIR/bin"
for b in tum_rgbd replica_rgbd sevenscenes_rgbd evaluate_rendering; do
  [[ -x "$BIN/$b" ]] || { echo "benchmark.sh: $BIN/$b not built (cmake --build $BUILD_DIR)" >&2; exit 2; }
done
OUT="${OUT:-$ROOT/out/benchmark-$(date -u +%Y%m%d-%H%M%S)}"
RUN_COMMIT="$(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo unknown)$(git -C "$ROOT" diff --quiet HEAD 2>/dev/null || echo +)"
mkdir -p "$OUT/runs" "$OUT/data" "$OUT/cfg"
RESULTS="$OUT/results.jsonl"
FAILURES=0
TOTAL=0
if [[ -z "$TABLES_ONLY" ]]; then
: > "$RESULTS"
LOG="$OUT/benchmark.log"
echo "benchmark: out=$OUT mode=$MODE device=$DEVICE runs=$RUNS" | tee "$LOG"

has_dataset() { [[ ",$DATASETS," == *",$1,"* ]]; }
# --scenes keeps only the named scenes (all when empty); checked before a synthetic scene is generated.
wanted() { [[ -z "$SCENE_FILTER" || " $SCENE_FILTER " == *" $1 "* ]]; }

# First cfg file matching a case-insensitive pattern (ERE) in a cfg folder, else empty.
find_cfg() { ls "$ROOT/cfg/$1" 2>/dev/null | grep -i -E "$2" | head -n1 | sed "s|^|$ROOT/cfg/$1/|"; }

# Scene registry: name|format|binary|sequence_dir|camera_yaml|mapper_prefix
SCENES=()
if has_dataset synthetic && [[ -x "$BIN/generate_synthetic" ]]; then
  W="${SYN_SIZE%x*}"; H="${SYN_SIZE#*x}"
  for spec in "synthetic_handheld:1:handheld" "synthetic_loop:2:loop"; do
    IFS=: read -r name seed motion <<< "$spec"
    wanted "$name" || continue
    dir="$OUT/data/$name"
    if [[ ! -f "$dir/camera.yaml" ]]; then
      "$BIN/generate_synthetic" --out "$dir" --format tum --frames "$SYN_FRAMES" --width "$W" --height "$H" \
        --seed "$seed" --motion "$motion" >> "$LOG" 2>&1 || { echo "generate_synthetic failed for $name (see $LOG)" >&2; continue; }
    fi
    # Tracker camera file: the generator's intrinsics and size (any --synthetic-size) plus the ORB /
    # RGB-D keys of cfg/orb_slam3/synthetic.yaml (or of the Kinect file if that is missing).
    cam="$OUT/cfg/$name.camera.yaml"
    orb_src="$ROOT/cfg/orb_slam3/synthetic.yaml"; [[ -f "$orb_src" ]] || orb_src="$ROOT/cfg/orb_slam3/sevenscenes.yaml"
    { cat "$dir/camera.yaml"; grep -E '^(ORBextractor\.|Stereo\.|Camera\.fps|Camera\.RGB|RGBD\.DepthNoise|Tracking\.)' "$orb_src"; } > "$cam"
    prefix="synthetic"; [[ -f "$ROOT/cfg/gaussian_mapper/synthetic_baseline.yaml" ]] || prefix="tum"
    SCENES+=("$name|tum|tum_rgbd|$dir|$cam|$prefix")
  done
fi
if has_dataset sevenscenes && [[ -d "$SHARED/7scenes-redkitchen-0000-0399" ]]; then
  SCENES+=("7s_redkitchen|sevenscenes|sevenscenes_rgbd|$SHARED/7scenes-redkitchen-0000-0399|$ROOT/cfg/orb_slam3/sevenscenes.yaml|sevenscenes")
fi
if has_dataset tum; then
  for seq in freiburg1_desk freiburg2_xyz freiburg3_long_office_household; do
    d="$DATA_DIR/tum/rgbd_dataset_$seq"
    [[ -d "$d" ]] || continue
    n="${seq:8:1}"
    cam="$(find_cfg orb_slam3 "(tum_?fr$n|tum$n|freiburg$n).*\.yaml$")"
    [[ -n "$cam" ]] || { echo "no cfg/orb_slam3 camera file for freiburg$n: skipping $seq" | tee -a "$LOG"; continue; }
    short="fr${n}_${seq#freiburg?_}"
    SCENES+=("$short|tum|tum_rgbd|$d|$cam|tum")
  done
fi
if has_dataset replica; then
  for s in office0 office1 office2 office3 office4 room0 room1 room2; do
    d="$DATA_DIR/replica/$s"
    [[ -d "$d" ]] || continue
    cam="$(find_cfg orb_slam3 "replica.*$s.*\.yaml$")"; [[ -n "$cam" ]] || cam="$(find_cfg orb_slam3 '^replica.*\.yaml$')"
    [[ -n "$cam" ]] || { echo "no cfg/orb_slam3 replica camera file: skipping $s" | tee -a "$LOG"; continue; }
    SCENES+=("$s|replica|replica_rgbd|$d|$cam|replica")
  done
fi
FILTERED=()
for line in "${SCENES[@]}"; do wanted "${line%%|*}" && FILTERED+=("$line"); done
SCENES=("${FILTERED[@]}")
if ((${#SCENES[@]} == 0)); then
  echo "benchmark.sh: no dataset present (datasets: $DATASETS; scenes: ${SCENE_FILTER:-all}; data dir: $DATA_DIR; shared: $SHARED)" >&2
  exit 2
fi
printf 'scenes:\n' | tee -a "$LOG"; printf '  %s\n' "${SCENES[@]}" | tee -a "$LOG"

# run_one <scene line> <variant> <run index> <iters or ''> <table tag>
run_one() {
  local line="$1" variant="$2" run="$3" iters="$4" tag="$5"
  IFS='|' read -r name format binary seqdir cam prefix <<< "$line"
  local mapper="$ROOT/cfg/gaussian_mapper/${prefix}_${variant}.yaml"
  local rundir="$OUT/runs/$tag/$name/$variant${iters:+_it$iters}/run$run"
  TOTAL=$((TOTAL + 1))
  if [[ ! -f "$mapper" ]]; then  # an experiment derived from a shipped file, or nothing
    local derived="$OUT/cfg/derived/${prefix}_${variant}.yaml"
    mkdir -p "$OUT/cfg/derived"
    if ! derived_mapper_file "$variant" "$derived" "$prefix" 2>/dev/null; then
      echo "missing $mapper: $name/$variant skipped" | tee -a "$LOG"; FAILURES=$((FAILURES + 1)); return
    fi
    mapper="$derived"
  fi
  mkdir -p "$rundir"
  local budget="$BUDGET"; [[ -n "$iters" ]] && budget=""  # the iteration table is fixed budgets by definition
  if [[ -n "$budget" || -n "$TRAINING_SCALE" ]]; then  # a copy of the shipped file, edited, kept beside the runs
    local b=""; [[ "$budget" == fixed ]] && b=fixed_per_keyframe; [[ "$budget" == continuous ]] && b=continuous
    local edits=()
    [[ -n "$b" ]] && edits+=(-e "s/^\(  budget:\) *[a-z_]*/\1 $b/")
    [[ -n "$TRAINING_SCALE" ]] && edits+=(-e "s/^\(  resolution_scale:\) *[0-9.]*/\1 $TRAINING_SCALE/")
    local copy="$OUT/cfg/$(basename "$mapper" .yaml)${iters:+_it}.yaml"
    mkdir -p "$OUT/cfg"
    sed "${edits[@]}" "$mapper" > "$copy"
    mapper="$copy"
  fi
  local args=("$cam" "$mapper" "$seqdir" "$rundir" --quiet --device "$DEVICE" --overwrite)
  [[ "$budget" == continuous ]] && args+=(--realtime)
  [[ "$MODE" == gt ]] && args+=(--gt-poses)
  local replay=""
  if ((${#REPLAY_LOGS[@]})); then
    replay="$(cd "$(dirname "${REPLAY_LOGS[(run - 1) % ${#REPLAY_LOGS[@]}]}")" && pwd)/$(basename "${REPLAY_LOGS[(run - 1) % ${#REPLAY_LOGS[@]}]}")"
    args+=(--replay-keyframes "$replay")
  fi
  [[ -n "$MAX_FRAMES" ]] && args+=(--max-frames "$MAX_FRAMES")
  [[ -n "$iters" ]] && args+=(--iterations-per-keyframe "$iters")
  [[ -n "$DETERMINISTIC" ]] && args+=("$DETERMINISTIC")
  # shellcheck disable=SC2206
  [[ -n "$EXTRA" ]] && args+=($EXTRA)
  local t0=$SECONDS
  if ! "$BIN/$binary" "${args[@]}" > "$rundir/run.log" 2>&1; then
    echo "FAILED: $binary ${args[*]} (see $rundir/run.log)" | tee -a "$LOG"; FAILURES=$((FAILURES + 1)); return
  fi
  local summary; summary="$(tail -n1 "$rundir/run.log")"
  if ! "$BIN/evaluate_rendering" "$rundir" "$seqdir" --device "$DEVICE" --stride "$EVAL_STRIDE" --strips 3 \
        --resolution-scale "$EVAL_SCALE" \
        > "$rundir/eval.log" 2>&1; then
    echo "FAILED: evaluate_rendering $rundir (see $rundir/eval.log)" | tee -a "$LOG"; FAILURES=$((FAILURES + 1)); return
  fi
  local eval; eval="$(tail -n1 "$rundir/eval.log")"
  # A map trained below the sensor's size is also scored at the size it trained at (its own box-downsampled
  # targets, in eval_train/): the full-size score alone mixes what the map learnt with how it looks magnified.
  local eval_train=null train_scale
  train_scale="$(sed -n 's/^  resolution_scale: *\([0-9.]*\).*/\1/p' "$rundir/mapper.yaml" 2>/dev/null | head -n1)"
  if [[ "$EVAL_SCALE" =~ ^1(\.0)?$ && "$train_scale" =~ ^0\.(5|25)$ ]]; then
    if "$BIN/evaluate_rendering" "$rundir" "$seqdir" --device "$DEVICE" --stride "$EVAL_STRIDE" --strips 0 \
         --resolution-scale "$train_scale" --eval-subdir eval_train > "$rundir/eval_train.log" 2>&1; then
      eval_train="$(tail -n1 "$rundir/eval_train.log")"
    else
      echo "FAILED: evaluate_rendering --resolution-scale $train_scale $rundir (see $rundir/eval_train.log)" | tee -a "$LOG"
      FAILURES=$((FAILURES + 1))
    fi
  fi
  # Each row carries the commit and the time of its own run, so that re-aggregated tables (--tables-only)
  # still say when and on what the runs were made.
  printf '{"table":"%s","scene":"%s","dataset":"%s","variant":"%s","run":%d,"iters":%s,"seconds":%d,"commit":"%s","replay":"%s","utc":"%s","summary":%s,"eval":%s,"eval_train":%s}\n' \
    "$tag" "$name" "$format" "$variant" "$run" "${iters:-null}" $((SECONDS - t0)) "$RUN_COMMIT" "$replay" \
    "$(date -u +%Y-%m-%dT%H:%M)" "$summary" "$eval" "$eval_train" >> "$RESULTS"
  echo "done: $tag $name $variant${iters:+ it=$iters} run$run ($((SECONDS - t0)) s)" | tee -a "$LOG"
}

# Main tables: every scene x variant x run with the YAML's own budget.
for line in "${SCENES[@]}"; do
  for variant in $VARIANTS; do
    for ((r = 1; r <= RUNS; ++r)); do run_one "$line" "$variant" "$r" "" main; done
  done
done
# Iteration-budget table: baseline vs +TPD+CS at fixed budgets per keyframe.
if [[ -n "$ITERS" ]]; then
  ITER_LINES=()
  for line in "${SCENES[@]}"; do
    name="${line%%|*}"
    if [[ -n "$ITER_SCENES" ]]; then
      [[ " $ITER_SCENES " == *" $name "* ]] && ITER_LINES+=("$line")
    elif [[ "$name" == fr1_desk || "$name" == fr2_xyz ]]; then
      ITER_LINES+=("$line")  # the paper averages fr1/desk and fr2/xyz
    fi
  done
  ((${#ITER_LINES[@]})) || ITER_LINES=("${SCENES[@]}")
  for line in "${ITER_LINES[@]}"; do
    for it in $ITERS; do
      for variant in $ITER_VARIANTS; do
        for ((r = 1; r <= ${ITER_RUNS:-$RUNS}; ++r)); do run_one "$line" "$variant" "$r" "$it" iters; done
      done
    done
  done
fi

fi  # TABLES_ONLY
COMMIT="$(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo unknown)"
CPU="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //') x $(nproc)"
GPU="$(command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name --format=csv,noheader | head -n1 || echo none)"
TRAINING_SCALE="$TRAINING_SCALE" python3 - "$RESULTS" "$OUT/tables.md" "$MODE" "$DEVICE" "$COMMIT" "$CPU" "$GPU" "$RUNS" <<'PY'
import json, math, os, sys, datetime
results_path, tables_path, mode, device, commit, cpu, gpu, runs = sys.argv[1:9]
rows = [json.loads(l) for l in open(results_path) if l.strip()]
for r in rows:  # generated sequences are stored in TUM layout but form their own group
    if r["scene"].startswith("synthetic"): r["dataset"] = "synthetic"
LABELS = {"baseline": "Baseline (Photo-SLAM)", "tpd_cs": "+TPD+CS", "tpd_cs_ed": "+TPD+CS+ED"}
# The variants that ran: the paper's three in their order, then any other config suffix (--variants) by name.
present = list(dict.fromkeys(r["variant"] for r in rows))
VARIANTS = [(v, LABELS[v]) for v in LABELS if v in present] + [(v, v) for v in present if v not in LABELS]
DATASET_NAMES = {"tum": "TUM RGB-D", "replica": "Replica", "sevenscenes": "7-Scenes", "synthetic": "Synthetic"}

def scales(key):  # the evaluation sizes the rows report (rows from before the key: the sensor's size, 1)
    return ", ".join(sorted({f"{(r.get('eval') or {}).get(key, 1.0):g}" for r in rows}))

def stats(vals):
    vals = [v for v in vals if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not vals: return None
    m = sum(vals) / len(vals)
    sd = math.sqrt(sum((v - m) ** 2 for v in vals) / len(vals))  # population std, as numpy.std
    return m, sd, len(vals)

def fmt(st, digits, scale=1.0):
    if st is None: return "n/a"
    m, sd, n = st
    return f"{m*scale:.{digits}f} ± {sd*scale:.{digits}f}" if n > 1 else f"{m*scale:.{digits}f}"

def pick(table, scene, variant, iters=None):
    return [r for r in rows if r["table"] == table and r["scene"] == scene and r["variant"] == variant
            and (iters is None or r["iters"] == iters)]

def metric(rs, key):
    out = []
    for r in rs:
        if key in ("psnr", "ssim", "lpips", "gaussians"): out.append(r["eval"].get(key))
        elif key in ("psnr_train", "ssim_train"): out.append((r.get("eval_train") or {}).get(key[:-6]))
        elif key == "fps":  # no tracker runs in mapping-only mode: n/a rather than 0
            out.append(None if r["summary"].get("mode", "").startswith("mapping_") else r["summary"].get("tracking_fps"))
        elif key == "ate": out.append(r["summary"].get("ate_rmse_m"))
        elif key == "mapgauss": out.append(r["summary"].get("gaussians"))
    return out

main = [r for r in rows if r["table"] == "main"]
scenes = []
for r in main:
    if (r["dataset"], r["scene"]) not in scenes: scenes.append((r["dataset"], r["scene"]))
L = []
# When and on what the runs were made (rows written before rows carried it: the aggregation's time and commit).
run_commits = sorted(set(r.get("commit") or commit for r in rows)) or [commit]
run_times = sorted(r["utc"] for r in rows if r.get("utc"))
when = (f"{run_times[0]} - {run_times[-1]} UTC" if run_times and run_times[0] != run_times[-1]
        else (f"{run_times[0]} UTC" if run_times else f"{datetime.datetime.utcnow():%Y-%m-%d %H:%M} UTC (aggregation)"))
training_scale = os.environ.get("TRAINING_SCALE") or "the mapper files' own training.resolution_scale"
replays = sorted({r.get("replay") for r in rows if r.get("replay")})
MODE_TEXT = ("mapping only from recorded SLAM runs (--replay-keyframes " + ", ".join(replays) + ")" if replays
             else "full SLAM" if mode == "slam" else "mapping only from ground-truth poses")
L.append(f"Runs made {when} at commit {', '.join(run_commits)}; CPU: {cpu}; GPU: {gpu}; "
         f"mapper device: {device}; mode: {MODE_TEXT}; "
         f"{runs} run(s) per cell, mean ± population std (one run: the value alone). Rendering metrics on every pose of the run's "
         f"CameraTrajectory_TUM.txt (evaluate_rendering), scored at {scales('resolution_scale')} of the sensor's size; training at "
         f"{training_scale}. LPIPS: n/a unless a TorchScript LPIPS module was given.")
L.append("")
L.append("### Rendering quality and tracking FPS per scene")
L.append("")
hdr = "| Dataset | Scene | " + " | ".join(f"{lab} PSNR↑ | SSIM↑ | LPIPS↓ | FPS↑" for _, lab in VARIANTS) + " |"
L.append(hdr)
L.append("|" + "---|" * (2 + 4 * len(VARIANTS)))
for ds in dict.fromkeys(d for d, _ in scenes):
    ds_scenes = [s for d, s in scenes if d == ds]
    for s in ds_scenes + ["**Average**"]:
        cells = []
        for v, _ in VARIANTS:
            if s == "**Average**":
                def avg(k):
                    ms = [stats(metric(pick("main", x, v), k)) for x in ds_scenes]
                    ms = [m[0] for m in ms if m]
                    return (sum(ms) / len(ms), 0.0, 1) if ms else None
                cells += [fmt(avg("psnr"), 2), fmt(avg("ssim"), 3), fmt(avg("lpips"), 3), fmt(avg("fps"), 1)]
            else:
                rs = pick("main", s, v)
                cells += [fmt(stats(metric(rs, "psnr")), 2), fmt(stats(metric(rs, "ssim")), 3),
                          fmt(stats(metric(rs, "lpips")), 3), fmt(stats(metric(rs, "fps")), 1)]
        L.append(f"| {DATASET_NAMES.get(ds, ds)} | {s} | " + " | ".join(cells) + " |")
if any(r.get("eval_train") for r in main):
    L.append("")
    L.append("### The same maps scored at the size they trained at (eval_train/: the frames box-downsampled as the "
             "mapper's targets)")
    L.append("")
    L.append("| Dataset | Scene | " + " | ".join(f"{lab} PSNR↑ | SSIM↑" for _, lab in VARIANTS) + " |")
    L.append("|" + "---|" * (2 + 2 * len(VARIANTS)))
    for ds, s in scenes:
        L.append(f"| {DATASET_NAMES.get(ds, ds)} | {s} | " + " | ".join(
            f"{fmt(stats(metric(pick('main', s, v), 'psnr_train')), 2)} | {fmt(stats(metric(pick('main', s, v), 'ssim_train')), 3)}"
            for v, _ in VARIANTS) + " |")
L.append("")
L.append("### Tracking accuracy (ATE RMSE in cm, mean ± std)")
L.append("")
L.append("| Dataset | Scene | " + " | ".join(lab for _, lab in VARIANTS) + " |")
L.append("|" + "---|" * (2 + len(VARIANTS)))
for ds, s in scenes:
    L.append(f"| {DATASET_NAMES.get(ds, ds)} | {s} | " +
             " | ".join(fmt(stats(metric(pick("main", s, v), "ate")), 2, 100.0) for v, _ in VARIANTS) + " |")
L.append("")
L.append("### Ablation (dataset averages of the per-scene means)")
L.append("")
L.append("| Dataset | " + " | ".join(f"{lab} PSNR↑ | SSIM↑ | LPIPS↓ | #Gaussians (K)" for _, lab in VARIANTS) + " |")
L.append("|" + "---|" * (1 + 4 * len(VARIANTS)))
for ds in dict.fromkeys(d for d, _ in scenes):
    ds_scenes = [s for d, s in scenes if d == ds]
    cells = []
    for v, _ in VARIANTS:
        for k, dg, sc in (("psnr", 2, 1), ("ssim", 3, 1), ("lpips", 3, 1), ("gaussians", 2, 1e-3)):
            ms = [stats(metric(pick("main", x, v), k)) for x in ds_scenes]
            ms = [m[0] for m in ms if m]
            cells.append(fmt((sum(ms) / len(ms), 0, 1), dg, sc) if ms else "n/a")
    L.append(f"| {DATASET_NAMES.get(ds, ds)} | " + " | ".join(cells) + " |")
it_rows = [r for r in rows if r["table"] == "iters"]
if it_rows:
    it_scenes = list(dict.fromkeys(r["scene"] for r in it_rows))
    L.append("")
    L.append(f"### Iteration budget (iterations per keyframe; average over {', '.join(it_scenes)})")
    L.append("")
    # One column per variant that ran in this table (--iter-variants; the paper's pair by default), per metric.
    it_vars = [v for v, _ in VARIANTS if any(r["variant"] == v for r in it_rows)]
    it_labels = {"baseline": "Base", "tpd_cs": "Ours"}
    L.append("| Iters / KF | " + " | ".join(f"{k} {it_labels.get(v, v)}" for k in ("PSNR", "SSIM", "LPIPS", "#Gaussians (K)")
                                          for v in it_vars) + " |")
    L.append("|" + "---|" * (1 + 4 * len(it_vars)))
    for it in sorted(set(r["iters"] for r in it_rows)):
        cells = []
        for k, dg, sc in (("psnr", 2, 1), ("ssim", 3, 1), ("lpips", 3, 1), ("gaussians", 2, 1e-3)):
            for v in it_vars:
                ms = [stats(metric(pick("iters", x, v, it), k)) for x in it_scenes]
                ms = [m for m in ms if m]
                if not ms: cells.append("n/a"); continue
                m = sum(a[0] for a in ms) / len(ms)
                sd = sum(a[1] for a in ms) / len(ms)
                cells.append(fmt((m, sd, 2 if int(runs) > 1 else 1), dg, sc))
        L.append(f"| {it} | " + " | ".join(cells) + " |")
open(tables_path, "w").write("\n".join(L) + "\n")
print("\n".join(L))
PY
echo "{\"runs\": $TOTAL, \"failures\": $FAILURES, \"results\": \"$RESULTS\", \"tables\": \"$OUT/tables.md\"}"
