# Sourced by scripts/benchmark.sh and the scripts/gpu_*.sh device scripts (not run on its own).
# derived_mapper_file VARIANT OUT [PREFIX]: cfg/gaussian_mapper/<PREFIX>_<VARIANT>.yaml (PREFIX: sevenscenes) into
# OUT; a VARIANT that is no shipped file may be one derived from one (an experiment, not a file) by suffixes, applied
# left to right:
# -noed (error-guided densification off), -edfull (ED at the training resolution under every budget,
# error_guided.max_focal_px and max_focal_px_continuous: 0),
# -cX (seeding.cs_coverage: X under every budget, cs_coverage_continuous 0), -abs (densification.abs_gradient:
# true with 4x the file's densify_grad_threshold), -fN (error_guided.max_focal_px: N under
# every budget, max_focal_px_continuous 0), -knn (seeding.scale_rule: knn, the baseline's seed scales: no
# CS), -notpd (densification.transmittance_preserving: false), -dW (optimization.depth_l1_weight: W), -sN
# (keyframes.min_num_initial_map_kfs: N, training starts at the N-th keyframe); e.g. geo-knn-noed = the baseline + TPD.
# Returns 2 for an unknown variant.
derived_mapper_file() {
  local v=$1 out=$2 prefix=${3:-sevenscenes} dir base=$1 edits=()
  dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/cfg/gaussian_mapper"
  while [[ ! -f $dir/${prefix}_$base.yaml ]]; do
    if [[ $base =~ ^(.+)-(noed|edfull|abs|knn|notpd|nopr|pr|c[0-9.]+|f[0-9]+|d[0-9.]+|s[0-9]+)$ ]]; then
      edits=("${BASH_REMATCH[2]}" "${edits[@]}"); base=${BASH_REMATCH[1]}
    else
      echo "unknown variant $v" >&2; return 2
    fi
  done
  cp "$dir/${prefix}_$base.yaml" "$out"
  local e
  for e in "${edits[@]}"; do
    case $e in
      noed) sed -i 's/^\(  enabled:\) *true/\1 false/' "$out" ;;
      edfull) sed -i -e 's/^\(  max_focal_px:\) *[0-9.]*/\1 0/' -e 's/^\(  max_focal_px_continuous:\) *[0-9.]*/\1 0/' "$out" ;;
      abs) perl -pi -e 's/^(  abs_gradient:) *false/$1 true/; s/^(  densify_grad_threshold:) *([0-9.eE+-]+)/"$1 " . ($2 * 4)/e' "$out" ;;
      knn) sed -i 's/^\(  scale_rule:\) *camera_aware/\1 knn/' "$out" ;;
      notpd) sed -i 's/^\(  transmittance_preserving:\) *true/\1 false/' "$out" ;;
      nopr) sed -i 's/^\(  pose_refinement:\) *true/\1 false/' "$out" ;;
      pr) grep -q '^  pose_refinement:' "$out" && sed -i 's/^\(  pose_refinement:\) *false/\1 true/' "$out" ||
            sed -i 's/^\(  sh_increase_interval:.*\)$/\1\n  pose_refinement: true/' "$out" ;;
      s*) sed -i "s/^\(  min_num_initial_map_kfs:\) *[0-9]*/\1 ${e#s}/" "$out" ;;
      d*) sed -i "s/^\(  depth_l1_weight:\) *[0-9.]*/\1 ${e#d}/" "$out" ;;
      f*) sed -i -e "s/^\(  max_focal_px:\) *[0-9.]*/\1 ${e#f}/" -e 's/^\(  max_focal_px_continuous:\) *[0-9.]*/\1 0/' "$out" ;;
      c*) sed -i -e "s/^\(  cs_coverage:\) *[0-9.]*/\1 ${e#c}/" -e 's/^\(  cs_coverage_continuous:\) *[0-9.]*/\1 0/' "$out" ;;
    esac
  done
  return 0
}
