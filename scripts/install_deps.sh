#!/usr/bin/env bash
# Installs every Debian 12 package that GeoGS-SLAM's build, tests and benchmarks need.
# Idempotent: packages already present are skipped by apt. Run as root, or as a user with sudo.
#   scripts/install_deps.sh            # install
#   scripts/install_deps.sh --check    # only report which packages are missing (exit 1 if any)
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev
  libopencv-dev libopencv-contrib-dev
  libceres-dev libsuitesparse-dev libgoogle-glog-dev libgflags-dev
  libyaml-cpp-dev nlohmann-json3-dev libcli11-dev
  libglfw3-dev libglm-dev libimgui-dev libgl-dev
  xvfb libgl1-mesa-dri  # the viewer's window tests: a virtual X display and Mesa's software OpenGL
  libgtest-dev libgmock-dev
  libtorch-dev
  libstb-dev libpng-dev libjpeg-dev
  libnanoflann-dev ccache
  clang-14 libclang-rt-14-dev libomp-14-dev  # scripts/fuzz.sh, scripts/ci_sanitizers.sh (libFuzzer, ASan, UBSan)
  python3  # scripts/benchmark.sh aggregates its results into Markdown tables
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [[ "${1:-}" == "--check" ]]; then
  if ((${#missing[@]})); then echo "missing: ${missing[*]}"; exit 1; fi
  echo "all ${#PACKAGES[@]} packages installed"; exit 0
fi

if ((${#missing[@]} == 0)); then
  echo "install_deps: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

SUDO=""
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "install_deps: not root and no sudo; install: ${missing[*]}" >&2; exit 1; }
  SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
echo "install_deps: installing ${missing[*]}"
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "install_deps: done"
