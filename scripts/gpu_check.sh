#!/usr/bin/env bash
# On a CUDA machine without the Debian dependencies: unpack the prefixes made by
# scripts/pack_gpu_prefix.sh, build the whole tree against the CUDA libtorch of the local PyTorch, run the
# `gpu`-labelled tests and the rasterizer benchmark. Optional: BENCH=1 also runs the mapping ablation
# (scripts/benchmark.sh --device cuda --mode gt) on SHARED (a folder holding 7scenes-redkitchen-*).
#   scripts/gpu_check.sh PREFIX_DIR [BUILD_DIR]
#   env: TARGETS (build only these targets), CTEST_REGEX (only the gpu tests matching it)
set -uo pipefail
cd "$(dirname "$0")/.."
P=$(readlink -f "$1"); B=${2:-build-gpu}
mkdir -p /tmp/geogs_devroot /tmp/geogs_gpudeps
tar -C /tmp/geogs_devroot -xJf "$P/devroot.tar.xz"; tar -C /tmp/geogs_gpudeps -xJf "$P/gpudeps.tar.xz"
source "$(dirname "${BASH_SOURCE[0]}")/gpu_env.sh"  # LD_LIBRARY_PATH of the prefixes, full_res_mapper_files
export CPATH=/tmp/geogs_gpudeps/usr/include:${CPATH:-}   # header-only nanoflann
TORCH=$(python3 -c 'import torch;print(torch.utils.cmake_prefix_path)') || { echo "no PyTorch" >&2; exit 1; }
cmake -S . -B "$B" -G Ninja -DCMAKE_BUILD_TYPE=Release -DGEOGS_WITH_CUDA=ON \
  -DCMAKE_CUDA_ARCHITECTURES="${CUDA_ARCH:-90}" \
  -DCMAKE_PREFIX_PATH="$TORCH;/tmp/geogs_devroot/usr;/tmp/geogs_gpudeps/usr" || exit 3
# TARGETS (optional): build only these (a short device call); then the benchmark is skipped.
# nproc honours OMP_NUM_THREADS: a caller that exported OMP_NUM_THREADS=1 for its runs would get a one-job build.
# shellcheck disable=SC2086
cmake --build "$B" -j "$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc)" ${TARGETS:+--target $TARGETS} || exit 4
(cd "$B" && ctest -L gpu --output-on-failure ${CTEST_REGEX:+-R "$CTEST_REGEX"}) ; rc=$?
[[ -z "${TARGETS:-}" ]] && "$B/bin/bench_rasterizer" | tail -12
if [[ "${BENCH:-0}" == 1 ]]; then
  for f in cfg/gaussian_mapper/sevenscenes_*.yaml; do sed -i 's/^\(  resolution_scale:\) *[0-9.]*/\1 1.0/' "$f"; done
  bash scripts/benchmark.sh --build-dir "$B" --device cuda --mode gt --shared "${SHARED:-../shared/data}" \
    --datasets sevenscenes --runs 3
  git checkout -- cfg/gaussian_mapper/   # the full-resolution edit was for this run only
fi
exit $rc
