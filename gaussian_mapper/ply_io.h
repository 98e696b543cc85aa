// The standard 3DGS PLY (as written by Kerbl et al.'s save_ply and read by the usual viewers):
//   format binary_little_endian 1.0, one element "vertex" with float properties, in this order:
//   x y z nx ny nz f_dc_0..2 f_rest_0..(3*(K-1)-1) opacity scale_0..2 rot_0..3
// where f_rest is stored CHANNEL-MAJOR (all R coefficients, then G, then B: 3DGS transposes the
// (N,K-1,3) tensor to (N,3,K-1) before flattening), opacity is the logit, scale the log-scale and
// rot the raw quaternion w x y z. Normals are written as zeros. Loading finds properties by name
// (any order; unknown scalar properties are skipped), so files of other 3DGS tools load too.
//
// Keyframe ids are not part of the viewer format; save appends an optional int property
// "keyframe_id" (viewers ignore unknown properties) and load reads it when present (else -1).
#pragma once

#include <string>

#include "gaussian_mapper/gaussian_model.h"

namespace geogs::mapper {

struct PlyWriteOptions {
  bool write_keyframe_ids = true;  ///< append the int property "keyframe_id"
};

/// Writes the model (any device) to `path`. Throws InputError if the file cannot be written.
void savePly(const GaussianModel& model, const std::string& path, const PlyWriteOptions& options = {});

/// Loads `path` into a fresh model on `device` (float32). The SH degree is inferred from the
/// number of f_rest properties (0, 9, 24 or 45 -> degree 0..3) and becomes both the max and the
/// active degree. Throws InputError naming the file and the problem: missing file, not a PLY,
/// not binary_little_endian, missing or duplicate required property, non-float required
/// property, list property, element other than vertex before it, f_rest count not 3*((d+1)^2-1), truncated data, non-finite values.
GaussianModel loadPly(const std::string& path, torch::Device device = torch::kCPU);

}  // namespace geogs::mapper
