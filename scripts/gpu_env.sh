# Sourced by the scripts/gpu_*.sh device scripts (not run on its own).
# The runtime libraries of the unpacked prefixes (gpu_check.sh unpacks .devroot's tarballs there).
GEOGS_DEVROOT_LIB=/tmp/geogs_devroot/usr/lib/x86_64-linux-gnu
GEOGS_GPUDEPS_LIB=/tmp/geogs_gpudeps/usr/lib/x86_64-linux-gnu
export LD_LIBRARY_PATH=$GEOGS_DEVROOT_LIB:$GEOGS_DEVROOT_LIB/blas:$GEOGS_DEVROOT_LIB/lapack:$GEOGS_GPUDEPS_LIB:${LD_LIBRARY_PATH:-}

# full_res_mapper_files DIR: copies of the shipped 7-Scenes mapper files training at full resolution (the shipped
# ones train at 1/4 for the CPU), in DIR.
full_res_mapper_files() {
  mkdir -p "$1"
  local f
  for f in cfg/gaussian_mapper/sevenscenes_*.yaml; do
    sed 's/^\(  resolution_scale:\) *[0-9.]*/\1 1.0/' "$f" > "$1/$(basename "$f")"
  done
}

# derived_mapper_file: the experiment variants (geo-knn, geo-c0.4665, ...), shared with scripts/benchmark.sh.
source "$(dirname "${BASH_SOURCE[0]}")/mapper_variants.sh"
