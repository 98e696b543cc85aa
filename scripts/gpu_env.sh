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
# shipped file may be one derived from one (an experiment, not a file) by suffixes, applied left to right:
# -noed (error-guided densification off), -edfull (ED at the training resolution, error_guided.max_focal_px: 0),
# -cX (seeding.cs_coverage: X under every budget, cs_coverage_continuous 0), -abs (densification.abs_gradient:
# true with 4x the file's densify_grad_threshold), -knn (seeding.scale_rule: knn, the baseline's seed scales: no
# CS), -notpd (densification.transmittance_preserving: false); e.g. geo-knn-noed = the baseline + TPD.
# Returns 2 for an unknown variant.
derived_mapper_file() {
  local v=$1 out=$2 dir=cfg/gaussian_mapper base=$1 edits=()
  while [[ ! -f $dir/sevenscenes_$base.yaml ]]; do
    if [[ $base =~ ^(.+)-(noed|edfull|abs|knn|notpd|c[0-9.]+)$ ]]; then
      edits=("${BASH_REMATCH[2]}" "${edits[@]}"); base=${BASH_REMATCH[1]}
    else
      echo "unknown variant $v" >&2; return 2
    fi
  done
  cp "$dir/sevenscenes_$base.yaml" "$out"
  local e
  for e in "${edits[@]}"; do
    case $e in
      noed) sed -i 's/^\(  enabled:\) *true/\1 false/' "$out" ;;
      edfull) sed -i 's/^\(  max_focal_px:\) *[0-9.]*/\1 0/' "$out" ;;
      abs) perl -pi -e 's/^(  abs_gradient:) *false/$1 true/; s/^(  densify_grad_threshold:) *([0-9.eE+-]+)/"$1 " . ($2 * 4)/e' "$out" ;;
      knn) sed -i 's/^\(  scale_rule:\) *camera_aware/\1 knn/' "$out" ;;
      notpd) sed -i 's/^\(  transmittance_preserving:\) *true/\1 false/' "$out" ;;
      c*) sed -i -e "s/^\(  cs_coverage:\) *[0-9.]*/\1 ${e#c}/" -e 's/^\(  cs_coverage_continuous:\) *[0-9.]*/\1 0/' "$out" ;;
    esac
  done
}
