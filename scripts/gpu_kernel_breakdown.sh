#!/usr/bin/env bash
# Per-kernel GPU time of the real mapping loop (one device call): sevenscenes_rgbd mapping only at full
# resolution under Nsight Compute, a window of consecutive launches in the steady state, each kernel's
# duration (gpu__time_duration, one replay pass each), summed per kernel name and divided by the window's
# training iterations. What the per-stage profile cannot say: which kernel inside "forward" or "backward"
# the time is in.
#   scripts/gpu_kernel_breakdown.sh PREFIX_DIR DATA_DIR   (same arguments as scripts/gpu_throughput.sh)
#   env: OUT, BUILD_DIR (build-gpu), SKIP_BUILD=1, VARIANTS ("geo baseline"), SKIP (launches before the window,
#        30000: ~1000 iterations in), COUNT (launches in the window, 1500), FRAMES (200)
set -uo pipefail
cd "$(dirname "$0")/.."
[[ $# -eq 2 ]] || { sed -n 2,10p "$0" >&2; exit 2; }
PREFIX=$1; DATA=$(readlink -f "$2")
B=${BUILD_DIR:-build-gpu}; OUT=${OUT:-/tmp/geogs_kernel_breakdown}; mkdir -p "$OUT"
if [[ "${SKIP_BUILD:-0}" != 1 ]]; then
  TARGETS=sevenscenes_rgbd CTEST_REGEX=NoTestHasThisName bash scripts/gpu_check.sh "$PREFIX" "$B" > "$OUT/build.log" 2>&1
  [[ -x $B/bin/sevenscenes_rgbd ]] || { tail -30 "$OUT/build.log"; exit 4; }
fi
source "$(dirname "${BASH_SOURCE[0]}")/gpu_env.sh"  # LD_LIBRARY_PATH of the prefixes, full_res_mapper_files
NCU=$(command -v ncu || ls /usr/local/cuda*/bin/ncu 2>/dev/null | head -1)
[[ -n "$NCU" ]] || { echo "ncu not found" >&2; exit 5; }
CFG=/tmp/geogs_cfg_full; full_res_mapper_files "$CFG"
for v in ${VARIANTS:-geo baseline}; do
  d=/tmp/geogs_ncu_$v; rm -rf "$d"
  OMP_NUM_THREADS=1 timeout 240 "$NCU" --metrics gpu__time_duration.sum --launch-skip "${SKIP:-30000}" \
    --launch-count "${COUNT:-1500}" --csv --print-units base --log-file "$OUT/ncu_$v.csv" \
    "$B/bin/sevenscenes_rgbd" cfg/orb_slam3/sevenscenes.yaml "$CFG/sevenscenes_$v.yaml" \
    "$DATA/7scenes-redkitchen-0000-0399" "$d" --device cuda --max-frames "${FRAMES:-200}" --quiet --gt-poses \
    > "$OUT/run_$v.log" 2>&1
  echo "$v: rc=$? gaussians=$(python3 -c "import json;print(json.load(open('$d/summary.json'))['gaussians'])" 2>/dev/null)"
  python3 - "$OUT/ncu_$v.csv" <<'EOF'
import csv, io, re, sys, collections
text = open(sys.argv[1]).read()
start = text.find('"ID"')
rows = list(csv.DictReader(io.StringIO(text[start:]))) if start >= 0 else []
tot = collections.defaultdict(float); cnt = collections.Counter()
for r in rows:
    if r.get("Metric Name") != "gpu__time_duration.sum": continue
    name = r["Kernel Name"]
    short = re.sub(r"\(.*", "", name)
    short = re.sub(r"<.*", "", short).split("::")[-1] if "at::native" in name or "cub" in name else short
    if "elementwise_kernel" in name or "vectorized_elementwise" in name:
        m = re.search(r"(\w+)_kernel_cuda|(\w+Functor)|(\w+)_kernel", name)
        short = "torch elementwise " + (next(g for g in m.groups() if g) if m else "")
    tot[short] += float(r["Metric Value"].replace(",", "")); cnt[short] += 1
# Iterations in the window: the forward's render kernel runs once per training iteration (and once per ED render).
iters = max((c for k, c in cnt.items() if "renderForward" in k), default=0) or 1
all_ns = sum(tot.values())
print(f"  window: {len(rows)} launches, {iters} renders, {all_ns/1e6:.3f} ms GPU, {all_ns/iters/1e3:.1f} us per render")
print(f"  {'kernel':60s} {'launches/it':>11s} {'us/it':>8s} {'share':>6s}")
for k, v in sorted(tot.items(), key=lambda kv: -kv[1])[:25]:
    print(f"  {k[:60]:60s} {cnt[k]/iters:11.2f} {v/iters/1e3:8.2f} {100*v/all_ns:5.1f}%")
EOF
done
