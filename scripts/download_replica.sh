#!/usr/bin/env bash
# Fetches the Replica RGB-D sequences in the NICE-SLAM layout (Straub et al. 2019, rendered by
# Zhu et al. for NICE-SLAM; office0-4, room0-2: results/frameNNNNNN.jpg, results/depthNNNNNN.png,
# traj.txt) into <data-dir>/replica/<scene>/, where scripts/benchmark.sh finds them. Never run by
# the build or the tests: it needs network access (about 12 GB).
#   scripts/download_replica.sh [data-dir]        (default: $GEOGS_DATA_DIR or ./data)
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
DATA_DIR="${1:-${GEOGS_DATA_DIR:-$ROOT/data}}"
URL="${REPLICA_URL:-https://cvg-data.inf.ethz.ch/nice-slam/data/Replica.zip}"
command -v unzip >/dev/null || { echo "download_replica: need unzip" >&2; exit 1; }
command -v curl >/dev/null || command -v wget >/dev/null || { echo "download_replica: need curl or wget" >&2; exit 1; }
mkdir -p "$DATA_DIR"
cd "$DATA_DIR"
if [[ -f replica/room0/traj.txt ]]; then echo "download_replica: $DATA_DIR/replica present"; exit 0; fi
echo "download_replica: $URL"
if command -v curl >/dev/null; then curl -fL --retry 3 -o Replica.zip "$URL"; else wget -O Replica.zip "$URL"; fi
unzip -q Replica.zip
rm -f Replica.zip
# The archive unpacks to Replica/<scene>/ (plus cam_params.json); the benchmark expects replica/.
[[ -d Replica ]] && { rm -rf replica; mv Replica replica; }
for s in office0 office1 office2 office3 office4 room0 room1 room2; do
  [[ -f "replica/$s/traj.txt" ]] || { echo "download_replica: replica/$s/traj.txt missing after unpacking" >&2; exit 1; }
done
echo "download_replica: scenes in $DATA_DIR/replica"
