#!/usr/bin/env bash
# The main job (the README's first command): on a fresh Debian 12 machine it installs the dependencies,
# builds, generates the embedded default synthetic sequence (a textured room, 300 frames 640x480, TUM
# layout, exact ground truth) and runs the whole system on it: ORB-SLAM3-style tracking + the Gaussian
# mapper (+TPD+CS by default) on the CPU, then full-trajectory evaluation. It prints the ATE and
# PSNR/SSIM; outputs land in $OUT/run (trajectories, map.ply, cameras.json, summary.json, eval/).
#   scripts/demo.sh                                  # BUILD_DIR=build OUT=out/demo FRAMES=300
#   VARIANT=baseline scripts/demo.sh                 # baseline | tpd_cs | tpd_cs_ed
#   FRAMES=60 WIDTH=320 HEIGHT=240 DEVICE=cuda scripts/demo.sh
# Under 10 minutes on 2 CPU cores without a GPU.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
OUT=${OUT:-out/demo}
FRAMES=${FRAMES:-300}
WIDTH=${WIDTH:-640}
HEIGHT=${HEIGHT:-480}
SEED=${SEED:-1}
VARIANT=${VARIANT:-tpd_cs}
DEVICE=${DEVICE:-cpu}
JOBS=${JOBS:-$(nproc)}
case "$VARIANT" in baseline|tpd_cs|tpd_cs_ed) ;; *) echo "demo.sh: VARIANT must be baseline, tpd_cs or tpd_cs_ed, got '$VARIANT'" >&2; exit 2 ;; esac

bash scripts/install_deps.sh
GEN=()
command -v ninja >/dev/null && GEN=(-G Ninja)
[[ -f "$BUILD_DIR/CMakeCache.txt" ]] || cmake -S . -B "$BUILD_DIR" "${GEN[@]}" -DCMAKE_BUILD_TYPE=Release
cmake --build "$BUILD_DIR" -j "$JOBS" --target generate_synthetic tum_rgbd evaluate_rendering evaluate_trajectory
BIN="$BUILD_DIR/bin"
SEQ="$OUT/seq"
RUN="$OUT/run"

# Idempotent: regenerate only when the settings changed (the generator is deterministic per seed).
SETTINGS="frames $FRAMES width $WIDTH height $HEIGHT seed $SEED"
if [[ -f "$SEQ/groundtruth.txt" && -f "$SEQ/.demo_settings" && "$(cat "$SEQ/.demo_settings")" == "$SETTINGS" ]]; then
  echo "== $SEQ is up to date ($SETTINGS)"
else
  echo "== generating $SEQ ($SETTINGS)"
  "$BIN/generate_synthetic" --out "$SEQ" --format tum --frames "$FRAMES" --width "$WIDTH" --height "$HEIGHT" \
    --seed "$SEED" --overwrite | tail -n 3
  echo "$SETTINGS" > "$SEQ/.demo_settings"
fi

# The tracker's camera file: the generated sequence's own intrinsics (any size) + the ORB / RGB-D keys
# of cfg/orb_slam3/synthetic.yaml.
CAM="$OUT/camera.yaml"
{ cat "$SEQ/camera.yaml"; grep -E '^(ORBextractor\.|Stereo\.|Camera\.fps|Camera\.RGB|RGBD\.DepthNoise|Tracking\.)' \
    cfg/orb_slam3/synthetic.yaml; } > "$CAM"

echo "== SLAM: tracking + Gaussian mapping ($VARIANT, device $DEVICE)"
rm -rf "$RUN"
"$BIN/tum_rgbd" "$CAM" "cfg/gaussian_mapper/synthetic_${VARIANT}.yaml" "$SEQ" "$RUN" --device "$DEVICE" --overwrite

echo "== trajectory accuracy (CameraTrajectory_TUM.txt vs ground truth)"
"$BIN/evaluate_trajectory" "$SEQ/groundtruth.txt" "$RUN/CameraTrajectory_TUM.txt" --max-dt 0.02 | tee "$OUT/ate.txt"
echo "== rendering quality on every frame of the trajectory"
"$BIN/evaluate_rendering" "$RUN" "$SEQ" --device "$DEVICE" | tee "$OUT/rendering.txt"
python3 - "$OUT/ate.txt" "$OUT/rendering.txt" <<'PY' || true
import json, sys
ate = json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])
ren = json.loads(open(sys.argv[2]).read().strip().splitlines()[-1])
print(f"== demo result: ATE RMSE {100 * ate['ate_rmse_m']:.2f} cm over {ate['pairs']} poses; "
      f"PSNR {ren['psnr']:.2f} dB, SSIM {ren['ssim']:.3f} over {ren['frames']} frames")
PY
