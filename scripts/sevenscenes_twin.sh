#!/usr/bin/env bash
# A synthetic twin of a 7-Scenes sequence (BENCHMARKS.md, "Tracking"): the generator's room followed
# by the sequence's ground-truth trajectory, in the 7-Scenes layout, then tracked like the real frames.
#   scripts/sevenscenes_twin.sh SEVEN_DIR OUT_DIR [generate_synthetic options...]
#   e.g. scripts/sevenscenes_twin.sh ../shared/data/7scenes-redkitchen-0000-0399 /tmp/twin \
#          --focal 585 --unregistered-depth --depth-noise 0.0015 --holes
# Writes OUT_DIR/gt_zup.txt (the trajectory as TUM, frame i at i/30 s, world rotated so that the mean camera
# "down" axis is -z: the generator's trajectory-driven motion expects a z-up world), OUT_DIR/data (the twin),
# OUT_DIR/camera.yaml (cfg/orb_slam3/sevenscenes.yaml with the generator's principal point; the twin is rendered with
# its rolling-shutter readout) and
# OUT_DIR/track (bench_tracking --deterministic). BUILD_DIR=build by default.
set -euo pipefail
[[ $# -ge 2 ]] || { sed -n 2,10p "$0" >&2; exit 2; }
SEVEN=$1; OUT=$2; shift 2
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
BIN="${BUILD_DIR:-$ROOT/build}/bin"
[[ -d "$SEVEN" ]] || { echo "sevenscenes_twin.sh: no such folder: $SEVEN" >&2; exit 2; }
mkdir -p "$OUT"
python3 - "$SEVEN" "$OUT/gt_zup.txt" <<'PY'
import glob, math, os, sys
seven, out = sys.argv[1:3]
files = sorted(glob.glob(os.path.join(seven, "frame-*.pose.txt")))
if not files: sys.exit(f"sevenscenes_twin.sh: no frame-*.pose.txt in {seven}")
Ms = []
for f in files:
    rows = [list(map(float, l.split())) for l in open(f) if l.strip()]
    if len(rows) != 4 or any(len(r) != 4 for r in rows) or not all(map(math.isfinite, sum(rows, []))):
        sys.exit(f"{f}: expected a finite 4x4 matrix")
    Ms.append(rows)
down = [sum(M[r][1] for M in Ms) for r in range(3)]  # camera y (image down) in the world, summed
n = math.sqrt(sum(x * x for x in down)); down = [x / n for x in down]
# Rodrigues rotation R taking `down` to (0, 0, -1).
axis = [down[1] * -1 - down[2] * 0, down[2] * 0 - down[0] * -1, down[0] * 0 - down[1] * 0]
s = math.sqrt(sum(x * x for x in axis)); c = -down[2]
I = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
if s < 1e-12: R = I
else:
    k = [x / s for x in axis]
    K = [[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]]
    KK = [[sum(K[i][m] * K[m][j] for m in range(3)) for j in range(3)] for i in range(3)]
    R = [[I[i][j] + s * K[i][j] + (1 - c) * KK[i][j] for j in range(3)] for i in range(3)]
def quat(M):  # (x, y, z, w) of a rotation matrix
    t = M[0][0] + M[1][1] + M[2][2]
    if t > 0:
        S = math.sqrt(t + 1) * 2; return ((M[2][1] - M[1][2]) / S, (M[0][2] - M[2][0]) / S, (M[1][0] - M[0][1]) / S, S / 4)
    i = max(range(3), key=lambda a: M[a][a]); j, k = (i + 1) % 3, (i + 2) % 3
    S = math.sqrt(1 + M[i][i] - M[j][j] - M[k][k]) * 2
    q = [0.0, 0.0, 0.0]; q[i] = S / 4; q[j] = (M[j][i] + M[i][j]) / S; q[k] = (M[k][i] + M[i][k]) / S
    return (q[0], q[1], q[2], (M[k][j] - M[j][k]) / S)
with open(out, "w") as f:
    f.write(f"# {seven}: T_world_cam with the world rotated so the mean camera down axis is -z\n")
    for i, M in enumerate(Ms):
        Rw = [[sum(R[a][m] * M[m][b] for m in range(3)) for b in range(3)] for a in range(3)]
        tw = [sum(R[a][m] * M[m][3] for m in range(3)) for a in range(3)]
        f.write("%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n" % ((i / 30.0,) + tuple(tw) + quat(Rw)))
PY
N=$(grep -vc '^#' "$OUT/gt_zup.txt")
# The twin's colour camera has the camera file's rolling-shutter readout (a --rolling-shutter S among the
# generator options replaces it, in the twin and in its camera.yaml alike).
RS=$(sed -n 's/^Camera1.RollingShutterReadout: *\([0-9.eE+-]*\).*/\1/p' "$ROOT/cfg/orb_slam3/sevenscenes.yaml")
RS=${RS:-0}
args=("$@")
for ((i = 0; i + 1 < ${#args[@]}; i++)); do [[ ${args[i]} == --rolling-shutter ]] && RS=${args[i + 1]}; done
"$BIN/generate_synthetic" --out "$OUT/data" --format sevenscenes --frames "$N" --trajectory "$OUT/gt_zup.txt" \
  --overwrite --rolling-shutter "$RS" "$@" | tail -n1
sed 's/^Camera1.cx: .*/Camera1.cx: 319.5/; s/^Camera1.cy: .*/Camera1.cy: 239.5/; /^Camera1.RollingShutterReadout:/d' \
  "$ROOT/cfg/orb_slam3/sevenscenes.yaml" > "$OUT/camera.yaml"
echo "Camera1.RollingShutterReadout: $RS" >> "$OUT/camera.yaml"
"$BIN/bench_tracking" "$OUT/camera.yaml" sevenscenes "$OUT/data" "$OUT/track" --quiet --deterministic | tail -n1
