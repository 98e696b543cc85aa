// Per-Gaussian math of the CPU reference rasterizer: SH colour, quaternion rotation, EWA
// projection, and their exact analytic derivatives. Templated on the scalar (float / double).
// Rule numbers refer to the "Conventions" block of cuda_rasterizer/rasterizer.h; equation numbers
// to Kerbl et al. 2023 (3DGS), which the paper (geometry-aware-online-mapping.tex, Sec. 3 "renderer
// R") uses unchanged.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "cuda_rasterizer/rasterizer.h"

namespace geogs::raster::detail {

template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using Mat3 = Eigen::Matrix<T, 3, 3>;
template <typename T>
using Mat23 = Eigen::Matrix<T, 2, 3>;

/// Number of SH basis functions of degree `deg`: (deg + 1)^2.
constexpr int shBasisCount(int deg) { return (deg + 1) * (deg + 1); }

/// Real SH basis Y_k(dir), k < (deg + 1)^2, in 3DGS's sign convention (rule 9). Optionally also
/// the gradient dY_k/d(x, y, z) treating x, y, z as independent (the caller projects it onto the
/// sphere through the normalisation).
template <typename T>
void shBasis(int deg, const Vec3<T>& dir, T* Y, Vec3<T>* dY) {
  const T x = dir.x(), y = dir.y(), z = dir.z();
  Y[0] = T(kShC0);
  if (dY) dY[0].setZero();
  if (deg < 1) return;
  const T c1 = T(kShC1);
  Y[1] = -c1 * y;
  Y[2] = c1 * z;
  Y[3] = -c1 * x;
  if (dY) {
    dY[1] = Vec3<T>(0, -c1, 0);
    dY[2] = Vec3<T>(0, 0, c1);
    dY[3] = Vec3<T>(-c1, 0, 0);
  }
  if (deg < 2) return;
  const T xx = x * x, yy = y * y, zz = z * z, xy = x * y, yz = y * z, xz = x * z;
  const T c20 = T(kShC2[0]), c21 = T(kShC2[1]), c22 = T(kShC2[2]), c23 = T(kShC2[3]), c24 = T(kShC2[4]);
  Y[4] = c20 * xy;
  Y[5] = c21 * yz;
  Y[6] = c22 * (2 * zz - xx - yy);
  Y[7] = c23 * xz;
  Y[8] = c24 * (xx - yy);
  if (dY) {
    dY[4] = Vec3<T>(c20 * y, c20 * x, 0);
    dY[5] = Vec3<T>(0, c21 * z, c21 * y);
    dY[6] = Vec3<T>(-2 * c22 * x, -2 * c22 * y, 4 * c22 * z);
    dY[7] = Vec3<T>(c23 * z, 0, c23 * x);
    dY[8] = Vec3<T>(2 * c24 * x, -2 * c24 * y, 0);
  }
  if (deg < 3) return;
  const T c30 = T(kShC3[0]), c31 = T(kShC3[1]), c32 = T(kShC3[2]), c33 = T(kShC3[3]), c34 = T(kShC3[4]),
          c35 = T(kShC3[5]), c36 = T(kShC3[6]);
  Y[9] = c30 * y * (3 * xx - yy);
  Y[10] = c31 * xy * z;
  Y[11] = c32 * y * (4 * zz - xx - yy);
  Y[12] = c33 * z * (2 * zz - 3 * xx - 3 * yy);
  Y[13] = c34 * x * (4 * zz - xx - yy);
  Y[14] = c35 * z * (xx - yy);
  Y[15] = c36 * x * (xx - 3 * yy);
  if (dY) {
    dY[9] = Vec3<T>(6 * c30 * xy, c30 * (3 * xx - 3 * yy), 0);
    dY[10] = Vec3<T>(c31 * yz, c31 * xz, c31 * xy);
    dY[11] = Vec3<T>(-2 * c32 * xy, c32 * (4 * zz - xx - 3 * yy), 8 * c32 * yz);
    dY[12] = Vec3<T>(-6 * c33 * xz, -6 * c33 * yz, c33 * (6 * zz - 3 * xx - 3 * yy));
    dY[13] = Vec3<T>(c34 * (4 * zz - 3 * xx - yy), -2 * c34 * xy, 8 * c34 * xz);
    dY[14] = Vec3<T>(2 * c35 * xz, -2 * c35 * yz, c35 * (xx - yy));
    dY[15] = Vec3<T>(c36 * (3 * xx - 3 * yy), -6 * c36 * xy, 0);
  }
}

/// Rotation matrix of the normalised quaternion qn = (w, x, y, z) (rule 3).
template <typename T>
Mat3<T> quatToRot(T w, T x, T y, T z) {
  Mat3<T> R;
  R << 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),  //
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),    //
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y);
  return R;
}

/// dL/dqn given dL/dR for R = quatToRot(qn) (entry-wise derivative of the matrix above).
template <typename T>
Eigen::Matrix<T, 4, 1> quatToRotBackward(T w, T x, T y, T z, const Mat3<T>& G) {
  Eigen::Matrix<T, 4, 1> g;
  g[0] = 2 * (-z * G(0, 1) + y * G(0, 2) + z * G(1, 0) - x * G(1, 2) - y * G(2, 0) + x * G(2, 1));
  g[1] = 2 * (y * G(0, 1) + z * G(0, 2) + y * G(1, 0) - w * G(1, 2) + z * G(2, 0) + w * G(2, 1)) -
         4 * x * (G(1, 1) + G(2, 2));
  g[2] = 2 * (x * G(0, 1) + w * G(0, 2) + x * G(1, 0) + z * G(1, 2) - w * G(2, 0) + z * G(2, 1)) -
         4 * y * (G(0, 0) + G(2, 2));
  g[3] = 2 * (-w * G(0, 1) + x * G(0, 2) + w * G(1, 0) + y * G(1, 2) + x * G(2, 0) + y * G(2, 1)) -
         4 * z * (G(0, 0) + G(1, 1));
  return g;
}

/// The camera in the scalar type T, with the quantities every Gaussian needs.
template <typename T>
struct CameraT {
  int width = 0, height = 0;
  T fx = 0, fy = 0, cx = 0, cy = 0, near_plane = 0, far_plane = 0;
  Mat3<T> R_cam_world;
  Vec3<T> t_cam_world;
  Vec3<T> campos;  // camera centre in world: -R^T t
  // Rule 4 clamp window of x/z and y/z: the image borders widened by 0.15 W (0.15 H) on each side,
  // which is 3DGS's 1.3 * tan(fov / 2) for a centred principal point.
  T lim_x_lo = 0, lim_x_hi = 0, lim_y_lo = 0, lim_y_hi = 0;

  explicit CameraT(const CameraParams& c) {
    width = c.width;
    height = c.height;
    fx = T(c.fx), fy = T(c.fy), cx = T(c.cx), cy = T(c.cy);
    near_plane = T(c.near_plane), far_plane = T(c.far_plane);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) R_cam_world(i, j) = T(c.T_cam_world[4 * i + j]);
      t_cam_world[i] = T(c.T_cam_world[4 * i + 3]);
    }
    campos = -R_cam_world.transpose() * t_cam_world;
    const T kMargin = T(0.15);  // (1.3 - 1) / 2 of the image size, see above
    lim_x_lo = -(cx + kMargin * T(width)) / fx;
    lim_x_hi = (T(width) - cx + kMargin * T(width)) / fx;
    lim_y_lo = -(cy + kMargin * T(height)) / fy;
    lim_y_hi = (T(height) - cy + kMargin * T(height)) / fy;
  }
};

/// Everything the blending stage needs about one Gaussian, plus the masks backward needs.
template <typename T>
struct Projected {
  T u = 0, v = 0, z = 0;           // pixel-space mean, view-space depth
  T conic_a = 0, conic_b = 0, conic_c = 0;  // inverse 2D covariance (A, B, C) of rule 4
  T opacity = 0;
  T color[3] = {0, 0, 0};
  bool color_clamped[3] = {false, false, false};  // pre-clamp value < 0 (rule 9/11)
  int radius = 0;                  // 0 = culled
  // Blending work bound (not a rule): pixels with A dx^2 + 2 B dx dy + C dy^2 > power_cut certainly
  // have alpha < kAlphaMin, so the CPU blender never visits them. power_cut = 2 (ln(255 opacity)
  // + kSkipMargin): the margin (alpha is then below 0.99 kAlphaMin) keeps the exact rule 8 test
  // authoritative near the threshold despite exp/log/sqrt rounding.
  T power_cut = 0;
  int tile_x0 = 0, tile_x1 = 0, tile_y0 = 0, tile_y1 = 0;  // covered tiles [x0, x1) x [y0, y1)
};

/// Reads Gaussian i of `in`.
template <typename T>
struct GaussianView {
  Vec3<T> mean, scale;
  T qw, qx, qy, qz, opacity;
  const T* sh;  // K x 3
  GaussianView(const GaussianInputs<T>& in, int K, int i)
      : mean(in.means[3 * i], in.means[3 * i + 1], in.means[3 * i + 2]),
        scale(in.scales[3 * i], in.scales[3 * i + 1], in.scales[3 * i + 2]),
        qw(in.rotations[4 * i]),
        qx(in.rotations[4 * i + 1]),
        qy(in.rotations[4 * i + 2]),
        qz(in.rotations[4 * i + 3]),
        opacity(in.opacities[i]),
        sh(in.sh + static_cast<size_t>(i) * static_cast<size_t>(K) * 3) {}
};

/// 3D covariance Sigma = Rq diag(s)^2 Rq^T (rule 3, Kerbl Eq. 6); also returns Rq and qn.
template <typename T>
Mat3<T> covariance3d(const GaussianView<T>& g, Mat3<T>* Rq_out, T qn[4], T* qnorm) {
  const T n = std::sqrt(g.qw * g.qw + g.qx * g.qx + g.qy * g.qy + g.qz * g.qz);
  qn[0] = g.qw / n, qn[1] = g.qx / n, qn[2] = g.qy / n, qn[3] = g.qz / n;
  *qnorm = n;
  const Mat3<T> Rq = quatToRot(qn[0], qn[1], qn[2], qn[3]);
  *Rq_out = Rq;
  const Mat3<T> M = Rq * g.scale.asDiagonal();
  return M * M.transpose();
}

/// Clamp of rule 4 with its derivative mask.
template <typename T>
inline T clampRatio(T r, T lo, T hi, bool* clamped) {
  *clamped = r < lo || r > hi;
  return std::min(hi, std::max(lo, r));
}

/// Forward projection of one Gaussian (rules 1-6 and 9). Leaves radius = 0 when culled.
template <typename T>
Projected<T> projectGaussian(const CameraT<T>& cam, int sh_degree, const GaussianView<T>& g, int grid_x,
                             int grid_y) {
  Projected<T> p;
  const Vec3<T> point_in_cam = cam.R_cam_world * g.mean + cam.t_cam_world;
  const T z = point_in_cam.z();
  if (!(z > cam.near_plane) || z > cam.far_plane) return p;  // rule 2
  const T inv_z = T(1) / z;
  p.u = cam.fx * point_in_cam.x() * inv_z + cam.cx;
  p.v = cam.fy * point_in_cam.y() * inv_z + cam.cy;
  p.z = z;

  Mat3<T> Rq;
  T qn[4], qnorm;
  const Mat3<T> Sigma = covariance3d(g, &Rq, qn, &qnorm);
  bool clx, cly;
  const T rx = clampRatio(point_in_cam.x() * inv_z, cam.lim_x_lo, cam.lim_x_hi, &clx);
  const T ry = clampRatio(point_in_cam.y() * inv_z, cam.lim_y_lo, cam.lim_y_hi, &cly);
  Mat23<T> J;
  J << cam.fx * inv_z, 0, -cam.fx * rx * inv_z,  //
      0, cam.fy * inv_z, -cam.fy * ry * inv_z;
  const Mat23<T> Tm = J * cam.R_cam_world;
  const Eigen::Matrix<T, 2, 2> cov = Tm * Sigma * Tm.transpose();  // Kerbl Eq. 5
  const T a = cov(0, 0) + T(kLowPass), b = cov(0, 1), c = cov(1, 1) + T(kLowPass);
  const T det = a * c - b * b;
  if (!(det > 0)) return p;
  const T inv_det = T(1) / det;
  p.conic_a = c * inv_det;
  p.conic_b = -b * inv_det;
  p.conic_c = a * inv_det;

  // Rule 5: opacity-aware radius.
  if (!(T(255) * g.opacity > T(1))) return p;
  const T half_diff = T(0.5) * (a - c);
  const T lambda_max = T(0.5) * (a + c) + std::sqrt(std::max(T(0), half_diff * half_diff + b * b));
  const T sigmas = std::min(T(3), std::sqrt(T(2) * std::log(T(255) * g.opacity)));
  const T extent = std::sqrt(lambda_max) * sigmas;
  // Rule 6. The float clamp before the int conversion keeps far-off means finite.
  const T r = std::ceil(extent);
  auto tileIndex = [](T coord, int grid) {
    const T t = std::floor(coord / T(kTileSize));
    return static_cast<int>(std::min(T(grid), std::max(T(0), t)));
  };
  // Exact cover of the pixels with |px - u| <= r: tiles floor((u - r) / 16) .. floor((u + r) / 16).
  p.tile_x0 = tileIndex(p.u - r, grid_x);
  p.tile_x1 = tileIndex(p.u + r + T(kTileSize), grid_x);
  p.tile_y0 = tileIndex(p.v - r, grid_y);
  p.tile_y1 = tileIndex(p.v + r + T(kTileSize), grid_y);
  if (p.tile_x1 <= p.tile_x0 || p.tile_y1 <= p.tile_y0) return p;
  // r >= 1 here (extent > 0); the min() only guards absurd covariances against int overflow.
  p.radius = static_cast<int>(std::min(r, T(1 << 30)));
  p.opacity = g.opacity;
  const T kSkipMargin = T(0.01);
  p.power_cut = T(2) * (std::log(T(255) * g.opacity) + kSkipMargin);

  // Rule 9: colour from SH along the viewing direction.
  const Vec3<T> view = g.mean - cam.campos;
  const Vec3<T> dir = view / view.norm();
  T Y[kMaxShCoeffs];
  shBasis<T>(sh_degree, dir, Y, nullptr);
  const int nb = shBasisCount(sh_degree);
  for (int ch = 0; ch < 3; ++ch) {
    T s = 0;
    for (int k = 0; k < nb; ++k) s += Y[k] * g.sh[3 * k + ch];
    s += T(0.5);
    p.color_clamped[ch] = s < 0;
    p.color[ch] = std::max(s, T(0));
  }
  return p;
}

/// Gradients of the loss w.r.t. the per-Gaussian quantities the blending stage used.
template <typename T>
struct ProjectedGrad {
  T u = 0, v = 0;                           // pixel-space mean
  T conic_a = 0, conic_b = 0, conic_c = 0;  // (A, B, C)
  T opacity = 0;
  T color[3] = {0, 0, 0};
  T z = 0;                                  // view-space depth (depth output)
};

/// Gradients w.r.t. one Gaussian's inputs.
template <typename T>
struct InputGrad {
  Vec3<T> mean = Vec3<T>::Zero(), scale = Vec3<T>::Zero();
  T quat[4] = {0, 0, 0, 0};
  T opacity = 0;
};

/// Backward of projectGaussian for a rendered (radius > 0) Gaussian: chains `pg` to the inputs
/// (rule 11). dL/dsh rows are written to `dsh` (K x 3, rows >= (deg+1)^2 zeroed).
template <typename T>
InputGrad<T> projectGaussianBackward(const CameraT<T>& cam, int sh_degree, int K, const GaussianView<T>& g,
                                     const Projected<T>& p, const ProjectedGrad<T>& pg, T* dsh) {
  InputGrad<T> out;
  out.opacity = pg.opacity;
  const Vec3<T> point_in_cam = cam.R_cam_world * g.mean + cam.t_cam_world;
  const T tx = point_in_cam.x(), ty = point_in_cam.y(), z = point_in_cam.z();
  const T inv_z = T(1) / z, inv_z2 = inv_z * inv_z;

  // --- SH colour (rule 9): c = max(0, sum_k Y_k(dir) sh_k + 0.5), dir = view / |view|.
  const Vec3<T> view = g.mean - cam.campos;
  const T view_norm = view.norm();
  const Vec3<T> dir = view / view_norm;
  T Y[kMaxShCoeffs];
  Vec3<T> dY[kMaxShCoeffs];
  shBasis<T>(sh_degree, dir, Y, dY);
  const int nb = shBasisCount(sh_degree);
  T gcol[3];
  for (int ch = 0; ch < 3; ++ch) gcol[ch] = p.color_clamped[ch] ? T(0) : pg.color[ch];
  Vec3<T> g_dir = Vec3<T>::Zero();
  for (int k = 0; k < K; ++k)
    for (int ch = 0; ch < 3; ++ch) dsh[3 * k + ch] = k < nb ? Y[k] * gcol[ch] : T(0);
  for (int k = 1; k < nb; ++k) {
    const T s = g.sh[3 * k] * gcol[0] + g.sh[3 * k + 1] * gcol[1] + g.sh[3 * k + 2] * gcol[2];
    g_dir += s * dY[k];
  }
  // d(v/|v|)/dv = (I - dir dir^T) / |v|
  out.mean = (g_dir - dir * dir.dot(g_dir)) / view_norm;

  // --- Conic (A, B, C) = (c, -b, a) / det  ->  cov2D entries (a, b, c).
  Mat3<T> Rq;
  T qn[4], qnorm;
  const Mat3<T> Sigma = covariance3d(g, &Rq, qn, &qnorm);
  bool clx, cly;
  const T rx = clampRatio(tx * inv_z, cam.lim_x_lo, cam.lim_x_hi, &clx);
  const T ry = clampRatio(ty * inv_z, cam.lim_y_lo, cam.lim_y_hi, &cly);
  Mat23<T> J;
  J << cam.fx * inv_z, 0, -cam.fx * rx * inv_z,  //
      0, cam.fy * inv_z, -cam.fy * ry * inv_z;
  const Mat23<T> Tm = J * cam.R_cam_world;
  const Eigen::Matrix<T, 2, 2> cov = Tm * Sigma * Tm.transpose();
  const T a = cov(0, 0) + T(kLowPass), b = cov(0, 1), c = cov(1, 1) + T(kLowPass);
  const T det = a * c - b * b;
  const T inv_det2 = T(1) / (det * det);
  const T gA = pg.conic_a, gB = pg.conic_b, gC = pg.conic_c;
  const T ga = (-c * c * gA + b * c * gB - b * b * gC) * inv_det2;
  const T gb = (2 * b * c * gA - (a * c + b * b) * gB + 2 * a * b * gC) * inv_det2;
  const T gc = (-b * b * gA + a * b * gB - a * a * gC) * inv_det2;
  // As a symmetric matrix (b appears in both off-diagonal entries of cov = Tm Sigma Tm^T).
  Eigen::Matrix<T, 2, 2> Gcov;
  Gcov << ga, T(0.5) * gb, T(0.5) * gb, gc;

  // --- cov = Tm Sigma Tm^T: dL/dSigma = Tm^T G Tm, dL/dTm = 2 G Tm Sigma.
  const Mat3<T> gSigma = Tm.transpose() * Gcov * Tm;
  const Mat23<T> gTm = T(2) * Gcov * Tm * Sigma;
  const Mat23<T> gJ = gTm * cam.R_cam_world.transpose();

  // --- Sigma = M M^T, M = Rq diag(s): dL/dM = 2 dL/dSigma M.
  const Mat3<T> M = Rq * g.scale.asDiagonal();
  const Mat3<T> gM = T(2) * gSigma * M;
  for (int j = 0; j < 3; ++j) out.scale[j] = Rq.col(j).dot(gM.col(j));
  const Mat3<T> gRq = gM * g.scale.asDiagonal();
  const Eigen::Matrix<T, 4, 1> gqn = quatToRotBackward(qn[0], qn[1], qn[2], qn[3], gRq);
  const T qn_dot = gqn[0] * qn[0] + gqn[1] * qn[1] + gqn[2] * qn[2] + gqn[3] * qn[3];
  for (int k = 0; k < 4; ++k) out.quat[k] = (gqn[k] - qn[k] * qn_dot) / qnorm;  // (I - qn qn^T)/|q|

  // --- J(point_in_cam) with the clamped ratios (rule 11): J02 = -fx rx / z.
  Vec3<T> g_cam = Vec3<T>::Zero();
  const T drx_dtx = clx ? T(0) : inv_z, drx_dz = clx ? T(0) : -tx * inv_z2;
  const T dry_dty = cly ? T(0) : inv_z, dry_dz = cly ? T(0) : -ty * inv_z2;
  g_cam.z() += -cam.fx * inv_z2 * gJ(0, 0) - cam.fy * inv_z2 * gJ(1, 1);
  g_cam.x() += -cam.fx * inv_z * drx_dtx * gJ(0, 2);
  g_cam.z() += (cam.fx * rx * inv_z2 - cam.fx * inv_z * drx_dz) * gJ(0, 2);
  g_cam.y() += -cam.fy * inv_z * dry_dty * gJ(1, 2);
  g_cam.z() += (cam.fy * ry * inv_z2 - cam.fy * inv_z * dry_dz) * gJ(1, 2);

  // --- u = fx tx / z + cx, v = fy ty / z + cy; depth z.
  g_cam.x() += cam.fx * inv_z * pg.u;
  g_cam.y() += cam.fy * inv_z * pg.v;
  g_cam.z() += -cam.fx * tx * inv_z2 * pg.u - cam.fy * ty * inv_z2 * pg.v + pg.z;

  out.mean += cam.R_cam_world.transpose() * g_cam;
  return out;
}

}  // namespace geogs::raster::detail
