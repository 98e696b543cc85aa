#!/usr/bin/env bash
# Fetches TUM RGB-D sequences (Sturm et al., IROS 2012; CC BY 4.0) into <data-dir>/tum/, where
# scripts/benchmark.sh and the examples find them. Never run by the build or the tests: it needs
# network access to the TUM server, which many machines (CI, the GPU machine) do not have.
#   scripts/download_tum.sh [data-dir] [sequence ...]
#   default data dir: $GEOGS_DATA_DIR or ./data; default sequences: the paper's three
#   (freiburg1_desk freiburg2_xyz freiburg3_long_office_household).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
DATA_DIR="${1:-${GEOGS_DATA_DIR:-$ROOT/data}}"
shift || true
SEQS=("$@")
((${#SEQS[@]})) || SEQS=(freiburg1_desk freiburg2_xyz freiburg3_long_office_household)
BASE="${TUM_BASE_URL:-https://cvg.cit.tum.de/rgbd/dataset}"
command -v curl >/dev/null || command -v wget >/dev/null || { echo "download_tum: need curl or wget" >&2; exit 1; }
mkdir -p "$DATA_DIR/tum"
cd "$DATA_DIR/tum"
for s in "${SEQS[@]}"; do
  [[ "$s" =~ ^freiburg([123])_[a-z0-9_]+$ ]] || { echo "download_tum: '$s' is not a TUM sequence name like freiburg1_desk" >&2; exit 2; }
  n="${BASH_REMATCH[1]}"
  dir="rgbd_dataset_$s"
  if [[ -f "$dir/rgb.txt" && -f "$dir/depth.txt" ]]; then echo "download_tum: $dir present"; continue; fi
  url="$BASE/freiburg$n/$dir.tgz"
  echo "download_tum: $url"
  if command -v curl >/dev/null; then curl -fL --retry 3 -o "$dir.tgz" "$url"; else wget -O "$dir.tgz" "$url"; fi
  tar xzf "$dir.tgz"
  rm -f "$dir.tgz"
  [[ -f "$dir/rgb.txt" ]] || { echo "download_tum: $dir.tgz did not contain $dir/rgb.txt" >&2; exit 1; }
done
echo "download_tum: sequences in $DATA_DIR/tum"
