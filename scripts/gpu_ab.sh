#!/usr/bin/env bash
# Same-machine A/B of a source change in one device call: build this tree, run the rows, swap in the old
# versions of the changed files, rebuild (only what they touch), run the same rows, restore. Throughput
# differs between device hosts more than most changes do (the loop's CPU side), so a before/after pair is
# only worth comparing from one machine.
#   scripts/gpu_ab.sh PREFIX_DIR DATA_DIR OLD_DIR
#     OLD_DIR mirrors repo paths: OLD_DIR/cuda_rasterizer/cuda/rasterizer_forward.cu replaces that file for "old"
#   env: ROWS ("gt_geo gt_baseline": names gpu_throughput.sh knows), RUNS (2 per row and side), OUT
set -uo pipefail
cd "$(dirname "$0")/.."
[[ $# -eq 3 ]] || { sed -n 2,9p "$0" >&2; exit 2; }
PREFIX=$1; DATA=$2; OLD=$(readlink -f "$3"); OUT=${OUT:-/tmp/geogs_ab}; mkdir -p "$OUT"
ROWS=${ROWS:-gt_geo gt_baseline}; RUNS=${RUNS:-2}
mapfile -t FILES < <(cd "$OLD" && find . -type f | sed 's|^\./||')
SAVE=$(mktemp -d)
for f in "${FILES[@]}"; do mkdir -p "$SAVE/$(dirname "$f")"; cp "$f" "$SAVE/$f"; done
side() {  # label
  for r in $(seq "$RUNS"); do
    OUT=$OUT/$1_$r ONLY="$ROWS" SKIP_BUILD=1 SKIP_BENCH=1 SKIP_NSYS=1 LIMIT=200 \
      bash scripts/gpu_throughput.sh "$PREFIX" "$DATA" > "$OUT/$1_$r.log" 2>&1
    sed "s/^{/{\"side\": \"$1\", \"run\": $r, /" "$OUT/$1_$r/runs.jsonl" >> "$OUT/ab.jsonl"
  done
}
T0=$(date +%s)
TARGETS="sevenscenes_rgbd" CTEST_REGEX=NoTestHasThisName bash scripts/gpu_check.sh "$PREFIX" build-gpu > "$OUT/build_new.log" 2>&1
echo "new built after $(( $(date +%s) - T0 )) s"; side new
for f in "${FILES[@]}"; do cp "$OLD/$f" "$f"; done
cmake --build build-gpu --target sevenscenes_rgbd > "$OUT/build_old.log" 2>&1 || tail -20 "$OUT/build_old.log"
echo "old built after $(( $(date +%s) - T0 )) s"; side old
# Restore and rebuild: the next call on this warm machine copies the tree with its own (older) mtimes, which
# would not make ninja rebuild over the old side's newer objects.
for f in "${FILES[@]}"; do cp "$SAVE/$f" "$f"; touch "$f"; done
cmake --build build-gpu --target sevenscenes_rgbd > "$OUT/build_restore.log" 2>&1 || tail -20 "$OUT/build_restore.log"
python3 - "$OUT/ab.jsonl" <<'PY'
import json, sys, collections
rows = collections.defaultdict(list)
for l in open(sys.argv[1]):
    d = json.loads(l); rows[(d["name"], d["side"])].append((d.get("it_per_s_busy"), d.get("gaussians")))
print(f"{'row':14s} {'side':4s} busy it/s per run (Gaussians)")
for (name, side), v in sorted(rows.items()):
    print(f"{name:14s} {side:4s} " + ", ".join(f"{b} ({g})" for b, g in v))
PY
echo "done after $(( $(date +%s) - T0 )) s"
