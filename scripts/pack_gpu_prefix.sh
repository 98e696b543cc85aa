#!/usr/bin/env bash
# Packs, on a Debian 12 machine, every build dependency that a bare CUDA machine (CUDA + a PyTorch with
# CUDA libtorch, no apt access) lacks into ONE relocatable prefix, so the whole tree builds there:
#   OpenCV core/imgproc/features2d/calib3d + Ceres   (via ../shared/tools/gpu-devroot.sh, when present)
#   Eigen, yaml-cpp, nlohmann-json, CLI11, GTest/GMock, stb, libpng, zlib, nanoflann   (Debian packages, unpacked)
# Usage:  scripts/pack_gpu_prefix.sh OUT_DIR      -> OUT_DIR/devroot.tar.xz and OUT_DIR/gpudeps.tar.xz
# On the GPU machine: scripts/gpu_check.sh OUT_DIR   (unpacks both, builds, runs the gpu tests).
set -euo pipefail
out=$(mkdir -p "$1" && readlink -f "$1")
here=$(cd "$(dirname "$0")/.." && pwd)
devroot_tool="$here/../shared/tools/gpu-devroot.sh"
if [[ ! -f "$out/devroot.tar.xz" ]]; then
  [[ -f "$devroot_tool" ]] || { echo "pack_gpu_prefix: $devroot_tool not found (OpenCV/Ceres prefix)" >&2; exit 1; }
  bash "$devroot_tool" "$out/devroot.tar.xz"
fi
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT; cd "$work"
apt-get download libeigen3-dev libyaml-cpp-dev libyaml-cpp0.7 nlohmann-json3-dev libcli11-dev libgtest-dev libgmock-dev googletest \
  libstb-dev libstb0 libpng-dev libpng16-16 zlib1g-dev libnanoflann-dev >/dev/null
mkdir root; for f in *.deb; do dpkg -x "$f" root; done
rm -rf root/usr/share/doc root/usr/share/man
tar -C root -cJf "$out/gpudeps.tar.xz" usr
echo "wrote $out/devroot.tar.xz and $out/gpudeps.tar.xz ($(du -ch "$out"/*.tar.xz | tail -1 | cut -f1))"
