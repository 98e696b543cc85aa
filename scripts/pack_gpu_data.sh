#!/usr/bin/env bash
# The device's copy of the shared 7-Scenes frames (../shared does not travel to the GPU machine): 200 frames
# with poses and the intrinsics, as DIR/7scenes-redkitchen-0000-0399, named in the device call's carry.
#   scripts/pack_gpu_data.sh DIR [development|held-out]
#     development (default): frames 0-199, the ones hyperparameters are chosen on.
#     held-out: frames 200-399 renumbered from 0 (so that every script's --max-frames 200 reads them), the ones
#               a frozen choice is accepted on.
#   env: SHARED (../shared/data)
set -euo pipefail
cd "$(dirname "$0")/.."
[[ $# -ge 1 && $# -le 2 ]] || { sed -n 2,9p "$0" >&2; exit 2; }
DIR=$1; WHICH=${2:-development}
SRC=${SHARED:-../shared/data}/7scenes-redkitchen-0000-0399
[[ -d $SRC ]] || { echo "pack_gpu_data.sh: $SRC: no such folder (the shared 7-Scenes frames)" >&2; exit 3; }
case $WHICH in
  development) FIRST=0 ;;
  held-out) FIRST=200 ;;
  *) echo "pack_gpu_data.sh: second argument = $WHICH: must be development or held-out" >&2; exit 2 ;;
esac
OUT=$DIR/7scenes-redkitchen-0000-0399
rm -rf "$OUT.tmp"; mkdir -p "$OUT.tmp"
for ((i = 0; i < 200; ++i)); do
  a=$(printf %06d $((i + FIRST))); b=$(printf %06d "$i")
  found=0
  for f in "$SRC"/frame-"$a".*; do
    [[ -e $f ]] || continue
    cp "$f" "$OUT.tmp/$(basename "$f" | sed "s/frame-$a/frame-$b/")"; found=1
  done
  (( found )) || { echo "pack_gpu_data.sh: $SRC/frame-$a.*: missing" >&2; exit 3; }
done
cp "$SRC/camera-intrinsics.txt" "$OUT.tmp/"
echo "$WHICH: frames $FIRST-$((FIRST + 199)) of $SRC, renumbered from 0" > "$OUT.tmp/PACKED_FROM.txt"
rm -rf "$OUT"; mv "$OUT.tmp" "$OUT"
echo "pack_gpu_data.sh: $OUT ($WHICH, $(du -sh "$OUT" | cut -f1))"
