#!/usr/bin/env bash
# Per-stage profile of the real mapper loop: runs a sequence with --profile (the mapper synchronises the
# device at every stage boundary and charges each stage's time; gaussian_mapper/stage_profile.h), then the
# same run without it (the loop's true speed), and prints a table (stage, calls, seconds, ms per call,
# share of the profiled training time) and, as the last line, one JSON object.
#   scripts/profile_mapping.sh [--build-dir build] [--device cpu|cuda] [--mode gt|slam] [--variant tpd_cs]
#                              [--dataset sevenscenes] [--sequence DIR] [--frames 100] [--resolution-scale S]
#                              [--out DIR]
#   --dataset sevenscenes|tum|replica|synthetic picks the binary and the cfg files; --sequence defaults to
#   ../shared/data/7scenes-redkitchen-0000-0399 for sevenscenes (other datasets need --sequence).
#   --resolution-scale rewrites training.resolution_scale in a temporary copy of the mapper file (the
#   shipped CPU files train at 0.25; use 1.0 on a GPU).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
BUILD="$ROOT/build"; DEVICE=cpu; MODE=gt; VARIANT=tpd_cs; DATASET=sevenscenes; SEQ=""; FRAMES=100; SCALE=""
OUT=""
while (($#)); do
  case "$1" in
    --build-dir) BUILD="$(cd "$2" && pwd)"; shift 2 ;;
    --device) DEVICE="$2"; shift 2 ;;
    --mode) MODE="$2"; shift 2 ;;
    --variant) VARIANT="$2"; shift 2 ;;
    --dataset) DATASET="$2"; shift 2 ;;
    --sequence) SEQ="$2"; shift 2 ;;
    --frames) FRAMES="$2"; shift 2 ;;
    --resolution-scale) SCALE="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    -h|--help) sed -n 2,12p "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "profile_mapping.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$MODE" in gt) MODE_ARGS=(--gt-poses) ;; slam) MODE_ARGS=() ;;
  *) echo "profile_mapping.sh: --mode must be gt or slam, got '$MODE'" >&2; exit 2 ;; esac
case "$DATASET" in
  sevenscenes) BIN=sevenscenes_rgbd; CAM=sevenscenes.yaml; SEQ=${SEQ:-$ROOT/../shared/data/7scenes-redkitchen-0000-0399} ;;
  tum) BIN=tum_rgbd; CAM=tum_fr1.yaml ;;
  replica) BIN=replica_rgbd; CAM=replica.yaml ;;
  synthetic) BIN=tum_rgbd; CAM=synthetic.yaml ;;
  *) echo "profile_mapping.sh: --dataset must be sevenscenes, tum, replica or synthetic, got '$DATASET'" >&2; exit 2 ;;
esac
[[ -n "$SEQ" && -d "$SEQ" ]] || { echo "profile_mapping.sh: --sequence '$SEQ' is not a directory" >&2; exit 2; }
MAPPER="$ROOT/cfg/gaussian_mapper/${DATASET}_${VARIANT}.yaml"
[[ -f "$MAPPER" ]] || { echo "profile_mapping.sh: no mapper file $MAPPER" >&2; exit 2; }
OUT=${OUT:-$(mktemp -d /tmp/geogs_profile.XXXXXX)}; mkdir -p "$OUT"
if [[ -n "$SCALE" ]]; then
  sed "s/^\(  resolution_scale:\) *[0-9.]*/\1 $SCALE/" "$MAPPER" > "$OUT/mapper.yaml"; MAPPER="$OUT/mapper.yaml"
fi
for p in profiled plain; do
  extra=(); [[ $p == profiled ]] && extra=(--profile)
  rm -rf "${OUT:?}/$p"
  "$BUILD/bin/$BIN" "$ROOT/cfg/orb_slam3/$CAM" "$MAPPER" "$SEQ" "$OUT/$p" --device "$DEVICE" \
    --max-frames "$FRAMES" --quiet "${MODE_ARGS[@]}" "${extra[@]}" > "$OUT/$p.log" 2>&1 ||
    { echo "profile_mapping.sh: the $p run failed (log: $OUT/$p.log)" >&2; tail -5 "$OUT/$p.log" >&2; exit 1; }
done
python3 - "$OUT" "$DEVICE" "$MODE" "$DATASET" "$VARIANT" <<'EOF'
import json, sys
out, device, mode, dataset, variant = sys.argv[1:6]
prof = json.load(open(f"{out}/profiled/mapper_stats.json"))
plain = json.load(open(f"{out}/plain/mapper_stats.json"))
summary = json.load(open(f"{out}/plain/summary.json"))
stages = prof.get("profile", {})
busy = prof["training_seconds"]
print(f"mapper loop profile: {dataset} {variant}, mode {mode}, device {device}, {prof['iterations']} iterations, "
      f"{prof['gaussians']} Gaussians at the end")
print(f"{'stage':<15} {'calls':>8} {'seconds':>10} {'ms/call':>10} {'first ms':>9} {'share':>7}")
for name, s in sorted(stages.items(), key=lambda kv: -kv[1]["seconds"]):
    print(f"{name:<15} {s['calls']:>8} {s['seconds']:>10.3f} {s['ms_per_call']:>10.3f} {s.get('first_call_ms', 0):>9.3f} {100 * s['seconds'] / busy:>6.1f}%")
print(f"{'(training)':<15} {prof['iterations']:>8} {busy:>10.3f} {1e3 * busy / max(1, prof['iterations']):>10.3f}")
ips = summary.get("mapping_iterations_per_second", {})
print(f"unprofiled run: {plain['iterations']} iterations, busy {plain['training_seconds']:.3f} s, "
      f"{ips.get('busy') or 0:.1f} it/s busy, {ips.get('wall') or 0:.1f} it/s wall")
print(json.dumps({"dataset": dataset, "variant": variant, "mode": mode, "device": device,
                  "iterations": plain["iterations"], "gaussians": plain["gaussians"],
                  "it_per_s_busy": ips.get("busy"), "it_per_s_wall": ips.get("wall"),
                  "profile": stages, "profiled_training_seconds": busy}))
EOF
