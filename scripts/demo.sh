#!/usr/bin/env bash
# Demo, stage 1 (foundation): builds the tools if needed, generates the embedded default synthetic
# sequence (a textured room, 300 frames 640x480, TUM layout, exact ground truth) into out/demo,
# loads it back through the TUM loader (decoding every frame), and evaluates a trajectory against its
# ground truth: here a copy of the ground truth with a known perturbation (1 cm noise + a 2 deg yaw drift),
# standing in for the SLAM estimate that the full system will produce.
#   scripts/demo.sh                       # BUILD_DIR=build, OUT=out/demo, FRAMES=300
#   FRAMES=60 WIDTH=320 HEIGHT=240 scripts/demo.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
OUT=${OUT:-out/demo}
FRAMES=${FRAMES:-300}
WIDTH=${WIDTH:-640}
HEIGHT=${HEIGHT:-480}
SEED=${SEED:-1}
JOBS=${JOBS:-$(nproc)}

if [[ ! -x "$BUILD_DIR/bin/generate_synthetic" || ! -x "$BUILD_DIR/bin/evaluate_trajectory" ]]; then
  GEN=()
  command -v ninja >/dev/null && GEN=(-G Ninja)
  [[ -f "$BUILD_DIR/CMakeCache.txt" ]] || cmake -S . -B "$BUILD_DIR" "${GEN[@]}" -DCMAKE_BUILD_TYPE=Release
  cmake --build "$BUILD_DIR" -j "$JOBS" --target generate_synthetic evaluate_trajectory
fi

# Idempotent: regenerate only when the settings changed (the generator is deterministic per seed).
SETTINGS="frames $FRAMES width $WIDTH height $HEIGHT seed $SEED"
if [[ -f "$OUT/groundtruth.txt" && -f "$OUT/.demo_settings" && "$(cat "$OUT/.demo_settings")" == "$SETTINGS" ]]; then
  echo "== $OUT is up to date ($SETTINGS)"
else
  echo "== generating $OUT ($SETTINGS)"
  "$BUILD_DIR/bin/generate_synthetic" --out "$OUT" --format tum --frames "$FRAMES" --width "$WIDTH" \
    --height "$HEIGHT" --seed "$SEED" --overwrite
  echo "$SETTINGS" > "$OUT/.demo_settings"
fi

echo "== dataset"
echo "frames listed in rgb.txt:   $(grep -vc '^#' "$OUT/rgb.txt")"
echo "frames listed in depth.txt: $(grep -vc '^#' "$OUT/depth.txt")"
echo "ground-truth poses:         $(grep -vc '^#' "$OUT/groundtruth.txt")"
echo "camera:                     $(grep -E 'Camera1.fx|Camera.width|Camera.height' "$OUT/camera.yaml" | tr '\n' ' ')"

# A perturbed estimate: deterministic per-frame noise (1 cm std) plus a yaw drift growing to 2 deg,
# applied to the ground truth positions (awk: no other tools needed).
EST="$OUT/estimate_perturbed.txt"
awk -v frames="$FRAMES" 'BEGIN { srand(7); pi = atan2(0, -1) }
  /^#/ { next }
  { n++; a = (n / frames) * 2 * pi / 180;  # yaw drift about the world z axis
    x = $2 * cos(a) - $3 * sin(a); y = $2 * sin(a) + $3 * cos(a); z = $4;
    # Box-Muller normal deviates, 1 cm standard deviation per axis.
    for (k = 0; k < 3; k++) { u1 = rand(); if (u1 < 1e-12) u1 = 1e-12; u2 = rand();
      e[k] = 0.01 * sqrt(-2 * log(u1)) * cos(2 * pi * u2) }
    printf "%s %.6f %.6f %.6f %s %s %s %s\n", $1, x + e[0], y + e[1], z + e[2], $5, $6, $7, $8 }' \
  "$OUT/groundtruth.txt" > "$EST"

echo "== load the dataset back (TUM loader, every frame decoded) and evaluate the perturbed estimate"
"$BUILD_DIR/bin/evaluate_trajectory" "tum:$OUT" "$EST" --max-dt 0.02 --load-frames | tee "$OUT/evaluation.txt"
