#!/usr/bin/env bash
# Long run with mapping on, on the CPU: does memory follow the map, and only the map?
#   scripts/long_run_memory.sh [--build-dir build] [--out DIR] [--moving 2000] [--stationary 1000]
#                              [--size 320x240]
# A generated sequence: --moving frames of the generator's hand-held motion, then --stationary frames at the last
# pose (the same images again: the tracker adds no keyframe, the mapper gets nothing new). tum_rgbd runs it
# threaded (tracking, local mapping, loop closing, the mapper), the synthetic baseline mapper file with a fixed
# 10 iterations per keyframe at half the frames' resolution, and writes resources.csv (RSS, threads and open files
# about once a second, with the frame, keyframe and Gaussian counts). Then, printed as a table and one JSON line:
#   * the model RSS = a + b x keyframes + c x Gaussians, least squares over the rows of the moving part, and its
#     largest residual relative to RSS (target < 5 %);
#   * the RSS growth over the stationary part, its last row vs its first (target < 2 %);
#   * threads and open files: their range while the run goes on, after the first keyframe (no growth: a
#     constant), and at the end, after the save (the worker threads joined).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
BUILD="$ROOT/build"; OUT=/tmp/geogs_long_run; MOVING=2000; STATIONARY=1000; SIZE=320x240
while (($#)); do
  case "$1" in
    --build-dir) BUILD="$(cd "$2" && pwd)"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --moving) MOVING="$2"; shift 2 ;;
    --stationary) STATIONARY="$2"; shift 2 ;;
    --size) SIZE="$2"; shift 2 ;;
    -h|--help) sed -n 2,14p "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "long_run_memory.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
W=${SIZE%x*}; H=${SIZE#*x}; BIN="$BUILD/bin"
rm -rf "$OUT"; mkdir -p "$OUT"
# 1. The moving part's poses, then the stationary part's: the last pose again, at 30 Hz.
"$BIN/generate_synthetic" --out "$OUT/moving" --format tum --frames "$MOVING" --width "$W" --height "$H" --seed 5 \
  > "$OUT/generate_moving.log" 2>&1
python3 - "$OUT/moving/groundtruth.txt" "$STATIONARY" > "$OUT/trajectory.txt" <<'EOF'
import sys
rows = [l.split() for l in open(sys.argv[1]) if l.strip() and not l.startswith('#')]
for r in rows: print(' '.join(r))
t, pose = float(rows[-1][0]), rows[-1][1:]
# (two poses beyond the last frame: the generator needs the trajectory to cover the frames' whole time span)
for i in range(1, int(sys.argv[2]) + 3): print(f"{t + i / 30.0:.6f} " + ' '.join(pose))
EOF
FRAMES=$((MOVING + STATIONARY))
"$BIN/generate_synthetic" --out "$OUT/seq" --format tum --frames "$FRAMES" --width "$W" --height "$H" --seed 5 \
  --trajectory "$OUT/trajectory.txt" > "$OUT/generate.log" 2>&1 || { tail -3 "$OUT/generate.log" >&2; exit 1; }
{ cat "$OUT/seq/camera.yaml"; grep -E '^(ORBextractor\.|Stereo\.|Camera\.fps|Camera\.RGB)' "$ROOT/cfg/orb_slam3/sevenscenes.yaml"; } \
  > "$OUT/camera.yaml"
# 2. The run.
start=$(date +%s)
"$BIN/tum_rgbd" "$OUT/camera.yaml" "$ROOT/cfg/gaussian_mapper/synthetic_baseline.yaml" "$OUT/seq" "$OUT/run" --quiet \
  --set training.budget=fixed_per_keyframe --set training.iterations_per_keyframe=10 \
  --set training.resolution_scale=0.5 --set output.save_keyframe_renders=false > "$OUT/run.log" 2>&1
echo "run: $FRAMES frames ${W}x${H} in $(( $(date +%s) - start )) s (log $OUT/run.log)"
# 3. The model.
python3 - "$OUT/run/resources.csv" "$MOVING" <<'EOF'
import csv, json, sys
rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(open(sys.argv[1]))]
moving_end = int(sys.argv[2])
# The last row is taken after the final mapping and the save (the closing keyframe and the tail's training grow
# the map there): it closes the run, it is not part of the stationary segment.
run, final = rows[:-1], rows[-1]
fit = [r for r in run if 0 < r["frame"] <= moving_end and r["keyframes"] > 0]
stat = [r for r in run if r["frame"] >= moving_end]
if len(fit) < 4: sys.exit(f"long_run_memory: only {len(fit)} samples in the moving part")
# Least squares for RSS = a + b kf + c G: the 3x3 normal equations, solved by Gaussian elimination.
X = [[1.0, r["keyframes"], r["gaussians"]] for r in fit]; y = [r["rss_bytes"] for r in fit]
A = [[sum(x[i] * x[j] for x in X) for j in range(3)] for i in range(3)]
v = [sum(x[i] * t for x, t in zip(X, y)) for i in range(3)]
for i in range(3):
    p = max(range(i, 3), key=lambda k: abs(A[k][i])); A[i], A[p] = A[p], A[i]; v[i], v[p] = v[p], v[i]
    for k in range(i + 1, 3):
        f = A[k][i] / A[i][i]
        for j in range(i, 3): A[k][j] -= f * A[i][j]
        v[k] -= f * v[i]
coef = [0.0] * 3
for i in reversed(range(3)): coef[i] = (v[i] - sum(A[i][j] * coef[j] for j in range(i + 1, 3))) / A[i][i]
res = [abs(t - sum(c * xi for c, xi in zip(coef, x))) / t for x, t in zip(X, y)]
growth = (stat[-1]["rss_bytes"] - stat[0]["rss_bytes"]) / stat[0]["rss_bytes"] if len(stat) >= 2 else None
after = [r for r in run if r["keyframes"] > 0]
out = {"bench": "long_run_memory", "samples": len(rows), "fit_samples": len(fit),
       "a_mb": coef[0] / 2**20, "b_kb_per_keyframe": coef[1] / 1024, "c_bytes_per_gaussian": coef[2],
       "max_residual": max(res), "rms_residual": (sum(r * r for r in res) / len(res)) ** 0.5,
       "keyframes": final["keyframes"], "gaussians": final["gaussians"],
       "rss_mb_end": final["rss_bytes"] / 2**20, "threads_end": final["threads"], "open_files_end": final["open_files"],
       "stationary_samples": len(stat), "stationary_growth": growth,
       "threads_range": [min(r["threads"] for r in after), max(r["threads"] for r in after)],
       "open_files_range": [min(r["open_files"] for r in after), max(r["open_files"] for r in after)],
       # After the start-up (pools and threads created on first use): the second half of the run.
       "threads_range_second_half": [min(r["threads"] for r in run if r["frame"] >= run[-1]["frame"] / 2),
                                     max(r["threads"] for r in run if r["frame"] >= run[-1]["frame"] / 2)]}
print(f"RSS = {out['a_mb']:.1f} MB + {out['b_kb_per_keyframe']:.1f} KB x keyframes + "
      f"{out['c_bytes_per_gaussian']:.0f} B x Gaussians over {len(fit)} samples: largest residual "
      f"{100 * out['max_residual']:.2f} % (target < 5 %), rms {100 * out['rms_residual']:.2f} %")
print(f"end (after the final mapping and the save): {out['keyframes']:.0f} keyframes, {out['gaussians']:.0f} Gaussians, "
      f"RSS {out['rss_mb_end']:.0f} MB, threads {out['threads_end']:.0f}, open files {out['open_files_end']:.0f}")
if growth is not None:
    print(f"stationary part ({len(stat)} samples): RSS growth {100 * growth:+.2f} % (target < 2 %)")
print(f"while running: threads {out['threads_range']} (second half {out['threads_range_second_half']}), "
      f"open files {out['open_files_range']} (after the first keyframe)")
print(json.dumps(out))
EOF
