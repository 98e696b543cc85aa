#!/usr/bin/env bash
# The viewer's rates on this machine (BENCHMARKS.md "Viewer"): view_map on a map of N Gaussians at 640x480 with
# the CPU rasterizer, the orbit turning by itself so that every UI frame needs a new full-resolution render.
# Starts its own Xvfb (Mesa's software GL) unless DISPLAY is set.
#   scripts/bench_viewer.sh [GAUSSIANS (20000)] [SECONDS (20)] [THREADS (2)]
# Prints view_map's table and JSON line (UI FPS, map renders per second, render ms median / p90).
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-20000}; SECONDS_RUN=${2:-20}; THREADS=${3:-2}
BIN=${BIN:-build/bin}
T=$(mktemp -d); trap 'rm -rf "$T"; [[ -n "${XPID:-}" ]] && kill $XPID 2>/dev/null || true' EXIT
# A room of surface-aligned Gaussians (SH degree 3) seen from inside, as bench_raster_cpu's scene: every
# Gaussian is in some view of the orbit.
python3 - "$T/map.ply" "$N" <<'PY'
import math, random, struct, sys
path, n = sys.argv[1], int(sys.argv[2])
random.seed(1)
props = ["x", "y", "z", "nx", "ny", "nz"] + [f"f_dc_{i}" for i in range(3)] + [f"f_rest_{i}" for i in range(45)] + \
        ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
with open(path, "wb") as f:
    f.write(("ply\nformat binary_little_endian 1.0\nelement vertex %d\n" % n).encode())
    for p in props: f.write(("property float %s\n" % p).encode())
    f.write(b"end_header\n")
    spacing = math.sqrt(2 * (8 * 3 + 8 * 6 + 3 * 6) / n)
    for i in range(n):
        wall = random.randrange(6); u, v = random.random(), random.random()
        x, y, z = (u - 0.5) * 8, (v - 0.5) * 3, (random.random() - 0.5) * 6
        s = [math.log(spacing)] * 3
        if wall < 2: x = (wall - 0.5) * 8; s[0] = math.log(0.05 * spacing)
        elif wall < 4: y = (wall - 2.5) * 3; s[1] = math.log(0.05 * spacing)
        else: z = (wall - 4.5) * 6; s[2] = math.log(0.05 * spacing)
        dc = [random.uniform(-1.5, 1.5) for _ in range(3)]
        rest = [random.uniform(-0.1, 0.1) for _ in range(45)]
        f.write(struct.pack("<62f", x, y, z, 0, 0, 0, *dc, *rest, random.uniform(0, 4), *s, 1, 0, 0, 0))
PY
CAM="$T/camera.yaml"
printf '%%YAML:1.0\nFile.version: "1.0"\nCamera.type: "PinHole"\nCamera1.fx: 525.0\nCamera1.fy: 525.0\nCamera1.cx: 319.5\nCamera1.cy: 239.5\nCamera1.k1: 0.0\nCamera1.k2: 0.0\nCamera1.p1: 0.0\nCamera1.p2: 0.0\nCamera.width: 640\nCamera.height: 480\n' > "$CAM"
if [[ -z "${DISPLAY:-}" ]]; then
  D=:$(( 200 + $$ % 300 )); Xvfb "$D" -screen 0 1280x1024x24 -nolisten tcp >/dev/null 2>&1 & XPID=$!
  sleep 1; export DISPLAY=$D
fi
echo "machine: $(lscpu | sed -n 's/^Model name: *//p') x $(nproc), $(date -u +%FT%TZ), commit $(git rev-parse --short HEAD)"
# The first view: inside the room, looking at a corner (camera-to-world, TUM order).
OMP_NUM_THREADS=$THREADS "$BIN/view_map" "$T/map.ply" "$CAM" --pose "0.5 0.2 0.5 0 0.38268 0 0.92388" \
  --benchmark "$SECONDS_RUN"
