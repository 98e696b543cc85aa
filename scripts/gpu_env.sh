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

# derived_mapper_file VARIANT OUT: cfg/gaussian_mapper/sevenscenes_<VARIANT>.yaml into OUT; a VARIANT that is no
# shipped file may be one derived from one (an experiment, not a file): <v>-noed (error-guided densification off),
# <v>-edfull (ED at the training resolution, error_guided.max_focal_px: 0), <v>-cX (seeding.cs_coverage: X under
# every budget, cs_coverage_continuous 0), <v>-abs (densification.abs_gradient: true with 4x the file's
# densify_grad_threshold). Returns 2 for an unknown variant.
derived_mapper_file() {
  local v=$1 out=$2 dir=cfg/gaussian_mapper
  if [[ -f $dir/sevenscenes_$v.yaml ]]; then cp "$dir/sevenscenes_$v.yaml" "$out"; return 0; fi
  local base=${v%-noed}; base=${base%-edfull}; base=${base%-abs}; base=${base%-c[0-9]*}
  [[ -f $dir/sevenscenes_$base.yaml ]] || { echo "unknown variant $v" >&2; return 2; }
  case $v in
    *-noed) sed 's/^\(  enabled:\) *true/\1 false/' "$dir/sevenscenes_$base.yaml" > "$out" ;;
    *-edfull) sed 's/^\(  max_focal_px:\) *[0-9.]*/\1 0/' "$dir/sevenscenes_$base.yaml" > "$out" ;;
    *-abs) perl -pe 's/^(  abs_gradient:) *false/$1 true/; s/^(  densify_grad_threshold:) *([0-9.eE+-]+)/"$1 " . ($2 * 4)/e' \
             "$dir/sevenscenes_$base.yaml" > "$out" ;;
    *) [[ "$v" =~ -c([0-9.]+)$ ]] || { echo "unknown variant $v" >&2; return 2; }
       sed -e "s/^\(  cs_coverage:\) *[0-9.]*/\1 ${BASH_REMATCH[1]}/" -e 's/^\(  cs_coverage_continuous:\) *[0-9.]*/\1 0/' \
         "$dir/sevenscenes_$base.yaml" > "$out" ;;
  esac
}
