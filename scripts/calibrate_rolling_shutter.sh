#!/usr/bin/env bash
# Rolling-shutter readout self-calibration, without ground truth: tracks a sequence with each candidate
# Camera1.RollingShutterReadout and picks the one with the lowest mean whitened reprojection chi2 of the
# tracker's own local-map inliers (bench_tracking's `track_chi2_mean`). A readout closer to the sensor's
# moves the keypoints nearer to where one pose per frame explains them. Runs are threaded (the chi2 is
# averaged over RUNS runs per value: tracking is chaotic at the 1% level). ATE is printed when the sequence
# has ground truth, for information only: it plays no part in the choice.
#   scripts/calibrate_rolling_shutter.sh CAMERA_YAML FORMAT SEQUENCE_DIR [OUT_DIR]
#   env: READOUTS (seconds, default "0 0.01 0.02 0.03"), RUNS (3), BUILD_DIR (build)
# Prints a table and a JSON line {"bench":"rolling_shutter_calibration", "best_readout_s": ...}.
set -euo pipefail
cd "$(dirname "$0")/.."
[[ $# -ge 3 ]] || { sed -n 2,10p "$0" >&2; exit 2; }
CAM=$1; FMT=$2; SEQ=$3; OUT=${4:-/tmp/geogs_rs_calibration}
BIN=${BUILD_DIR:-build}/bin/bench_tracking
[[ -x $BIN ]] || { echo "missing $BIN: cmake --build ${BUILD_DIR:-build} --target bench_tracking" >&2; exit 1; }
mkdir -p "$OUT"
: > "$OUT/runs.jsonl"
for r in $(seq 1 "${RUNS:-3}"); do
  for s in ${READOUTS:-0 0.01 0.02 0.03}; do
    line=$("$BIN" "$CAM" "$FMT" "$SEQ" "$OUT/run_${s}_$r" --quiet --rolling-shutter "$s" | tail -1)
    [[ $line == \{* ]] || { echo "bench_tracking failed for readout $s (run $r)" >&2; exit 1; }
    echo "$line" >> "$OUT/runs.jsonl"
  done
done
python3 - "$OUT/runs.jsonl" <<'PY'
import json, sys
from collections import defaultdict
rows = defaultdict(list)
for line in open(sys.argv[1]):
    j = json.loads(line)
    rows[j["rolling_shutter_s"]].append(j)
print("| readout (ms) | runs | mean chi2 (GT-free) | inliers per run | lost | ATE RMSE (cm), information only |")
print("|---|---|---|---|---|---|")
best = None
for s in sorted(rows):
    r = rows[s]
    chi = sum(j["track_chi2_mean"] for j in r) / len(r)
    inl = sum(j["track_inliers"] for j in r) / len(r)
    ate = ", ".join("%.2f" % (100 * j["ate_rmse_m"]) for j in r)
    print("| %.1f | %d | %.4f | %.0f | %d | %s |" % (1e3 * s, len(r), chi, inl, sum(j["lost"] for j in r), ate))
    if best is None or chi < best[1]:
        best = (s, chi)
print(json.dumps({"bench": "rolling_shutter_calibration", "sequence": rows[best[0]][0]["sequence"],
                  "best_readout_s": best[0], "best_chi2_mean": round(best[1], 5),
                  "candidates_s": sorted(rows), "runs": len(next(iter(rows.values())))}))
PY
