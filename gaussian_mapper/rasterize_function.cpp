#include "gaussian_mapper/rasterize_function.h"

#include <cmath>
#include <string>
#include <vector>

#include "core/error.h"
#include "gaussian_mapper/torch_utils.h"

#ifdef GEOGS_MAPPER_CUDA
#include <c10/cuda/CUDAGuard.h>
#endif

namespace geogs::mapper {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

namespace {

constexpr int kCamFields = 6 + 12 + 2;  // w h fx fy cx cy, T (12), near far
constexpr int kSetFields = 2 + 3;       // sh_degree sh_coeffs, background (3)

// The camera and settings travel to backward as one CPU double tensor in ctx->saved_data (an
// IValue holds tensors in every libtorch version; custom structs would need registration).
torch::Tensor packParams(const raster::CameraParams& c, const raster::RasterSettings& s) {
  std::vector<double> v = {double(c.width), double(c.height), c.fx, c.fy, c.cx, c.cy};
  for (float x : c.T_cam_world) v.push_back(x);
  v.push_back(c.near_plane);
  v.push_back(c.far_plane);
  v.push_back(s.sh_degree);
  v.push_back(s.sh_coeffs);
  for (float b : s.background) v.push_back(b);
  return torch::tensor(v, torch::kFloat64);
}

void unpackParams(const torch::Tensor& t, raster::CameraParams& c, raster::RasterSettings& s) {
  const double* v = t.data_ptr<double>();
  c.width = static_cast<int>(v[0]);
  c.height = static_cast<int>(v[1]);
  c.fx = static_cast<float>(v[2]);
  c.fy = static_cast<float>(v[3]);
  c.cx = static_cast<float>(v[4]);
  c.cy = static_cast<float>(v[5]);
  for (int i = 0; i < 12; ++i) c.T_cam_world[i] = static_cast<float>(v[6 + i]);
  c.near_plane = static_cast<float>(v[18]);
  c.far_plane = static_cast<float>(v[19]);
  s.sh_degree = static_cast<int>(v[kCamFields]);
  s.sh_coeffs = static_cast<int>(v[kCamFields + 1]);
  for (int i = 0; i < 3; ++i) s.background[i] = static_cast<float>(v[kCamFields + 2 + i]);
}
static_assert(kCamFields + kSetFields == 25, "packParams layout");

template <typename T>
raster::GaussianInputs<T> inputsOf(const torch::Tensor& means, const torch::Tensor& scales, const torch::Tensor& rotations,
                                   const torch::Tensor& opacities, const torch::Tensor& sh) {
  raster::GaussianInputs<T> in;
  in.num_gaussians = static_cast<int>(means.size(0));
  in.means = means.data_ptr<T>();
  in.scales = scales.data_ptr<T>();
  in.rotations = rotations.data_ptr<T>();
  in.opacities = opacities.data_ptr<T>();
  in.sh = sh.data_ptr<T>();
  return in;
}

}  // namespace

raster::CameraParams makeCameraParams(const PinholeIntrinsics& intr, const Eigen::Isometry3d& T_cam_world, float near_plane,
                                      float far_plane) {
  raster::CameraParams c;
  c.width = intr.width;
  c.height = intr.height;
  c.fx = static_cast<float>(intr.fx);
  c.fy = static_cast<float>(intr.fy);
  c.cx = static_cast<float>(intr.cx);
  c.cy = static_cast<float>(intr.cy);
  const Eigen::Matrix<double, 3, 4> m = T_cam_world.matrix().topRows<3>();
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 4; ++k) c.T_cam_world[r * 4 + k] = static_cast<float>(m(r, k));
  c.near_plane = near_plane;
  c.far_plane = far_plane;
  return c;
}

variable_list RasterizeGaussiansFunction::forward(AutogradContext* ctx, torch::Tensor means, torch::Tensor scales,
                                                  torch::Tensor rotations, torch::Tensor opacities, torch::Tensor sh,
                                                  torch::Tensor means2d, const raster::CameraParams& camera,
                                                  const raster::RasterSettings& settings) {
  (void)means2d;  // only a handle whose gradient receives dL/dmeans2d
  means = means.contiguous();
  scales = scales.contiguous();
  rotations = rotations.contiguous();
  opacities = opacities.contiguous();
  sh = sh.contiguous();
  const int64_t n = means.size(0);
  const int h = camera.height, w = camera.width;
  const auto opt = means.options();
  torch::Tensor color = torch::empty({3, h, w}, opt);
  torch::Tensor depth = torch::empty({1, h, w}, opt);
  torch::Tensor alpha = torch::empty({1, h, w}, opt);
  torch::Tensor radii = torch::zeros({n}, opt.dtype(torch::kInt32));
  ctx->saved_data["params"] = packParams(camera, settings);

  if (means.is_cuda()) {
#ifdef GEOGS_MAPPER_CUDA
    const c10::cuda::CUDAGuard guard(means.device());
    const auto byte_opt = opt.dtype(torch::kUInt8);
    torch::Tensor geom = torch::empty({0}, byte_opt), binning = torch::empty({0}, byte_opt), image = torch::empty({0}, byte_opt);
    auto allocFor = [](torch::Tensor& buf) {
      return [&buf](size_t bytes) -> char* {
        buf.resize_({static_cast<int64_t>(bytes)});
        return reinterpret_cast<char*>(buf.data_ptr());
      };
    };
    raster::RenderOutputs<float> out{color.data_ptr<float>(), depth.data_ptr<float>(), alpha.data_ptr<float>(),
                                     radii.data_ptr<int32_t>()};
    const raster::CudaForwardState st =
        raster::forwardCuda(camera, settings, inputsOf<float>(means, scales, rotations, opacities, sh), out, allocFor(geom),
                            allocFor(binning), allocFor(image), currentCudaStream(means.device()));
    ctx->saved_data["num_rendered"] = static_cast<int64_t>(st.num_rendered);
    ctx->save_for_backward({means, scales, rotations, opacities, sh, geom, binning, image});
#else
    throwInputError("RasterizeGaussiansFunction", "device", means.device(), "needs a build with GEOGS_MAPPER_CUDA");
#endif
  } else {
    if (means.scalar_type() == torch::kFloat64) {
      raster::RenderOutputs<double> out{color.data_ptr<double>(), depth.data_ptr<double>(), alpha.data_ptr<double>(),
                                        radii.data_ptr<int32_t>()};
      raster::forwardCpu<double>(camera, settings, inputsOf<double>(means, scales, rotations, opacities, sh), out);
    } else {
      raster::RenderOutputs<float> out{color.data_ptr<float>(), depth.data_ptr<float>(), alpha.data_ptr<float>(),
                                       radii.data_ptr<int32_t>()};
      raster::forwardCpu<float>(camera, settings, inputsOf<float>(means, scales, rotations, opacities, sh), out);
    }
    ctx->save_for_backward({means, scales, rotations, opacities, sh});
  }
  torch::Tensor visibility = radii > 0;
  ctx->mark_non_differentiable({radii, visibility});
  return {color, depth, alpha, radii, visibility};
}

variable_list RasterizeGaussiansFunction::backward(AutogradContext* ctx, variable_list grad_outputs) {
  raster::CameraParams camera;
  raster::RasterSettings settings;
  unpackParams(ctx->saved_data["params"].toTensor(), camera, settings);
  const variable_list saved = ctx->get_saved_variables();
  const torch::Tensor &means = saved[0], &scales = saved[1], &rotations = saved[2], &opacities = saved[3], &sh = saved[4];
  const int64_t n = means.size(0);
  const int h = camera.height, w = camera.width;
  const auto opt = means.options();

  // Undefined output grads (outputs that did not reach the loss) are zero; depth/alpha may be null.
  torch::Tensor g_color = grad_outputs[0].defined() ? grad_outputs[0].to(opt).contiguous() : torch::zeros({3, h, w}, opt);
  torch::Tensor g_depth = grad_outputs[1].defined() ? grad_outputs[1].to(opt).contiguous() : torch::Tensor();
  torch::Tensor g_alpha = grad_outputs[2].defined() ? grad_outputs[2].to(opt).contiguous() : torch::Tensor();

  // Zeroed: the CUDA kernels accumulate; the CPU reference overwrites (harmless).
  torch::Tensor d_means = torch::zeros({n, 3}, opt), d_scales = torch::zeros({n, 3}, opt),
                d_rot = torch::zeros({n, 4}, opt), d_op = torch::zeros({n, 1}, opt),
                d_sh = torch::zeros_like(sh, torch::MemoryFormat::Contiguous), d_m2d = torch::zeros({n, 2}, opt);

  if (means.is_cuda()) {
#ifdef GEOGS_MAPPER_CUDA
    const c10::cuda::CUDAGuard guard(means.device());
    raster::CudaForwardState st;
    st.geometry = reinterpret_cast<const char*>(saved[5].data_ptr());
    st.binning = reinterpret_cast<const char*>(saved[6].data_ptr());
    st.image = reinterpret_cast<const char*>(saved[7].data_ptr());
    st.num_rendered = static_cast<int>(ctx->saved_data["num_rendered"].toInt());
    raster::OutputGrads<float> dout{g_color.data_ptr<float>(), g_depth.defined() ? g_depth.data_ptr<float>() : nullptr,
                                    g_alpha.defined() ? g_alpha.data_ptr<float>() : nullptr};
    raster::GaussianGrads<float> gr{d_means.data_ptr<float>(), d_scales.data_ptr<float>(), d_rot.data_ptr<float>(),
                                    d_op.data_ptr<float>(), d_sh.data_ptr<float>(), d_m2d.data_ptr<float>()};
    raster::backwardCuda(camera, settings, inputsOf<float>(means, scales, rotations, opacities, sh), st, dout, gr,
                         currentCudaStream(means.device()));
#else
    throwInputError("RasterizeGaussiansFunction::backward", "device", means.device(), "needs a build with GEOGS_MAPPER_CUDA");
#endif
  } else if (means.scalar_type() == torch::kFloat64) {
    raster::OutputGrads<double> dout{g_color.data_ptr<double>(), g_depth.defined() ? g_depth.data_ptr<double>() : nullptr,
                                     g_alpha.defined() ? g_alpha.data_ptr<double>() : nullptr};
    raster::GaussianGrads<double> gr{d_means.data_ptr<double>(), d_scales.data_ptr<double>(), d_rot.data_ptr<double>(),
                                     d_op.data_ptr<double>(), d_sh.data_ptr<double>(), d_m2d.data_ptr<double>()};
    raster::backwardCpu<double>(camera, settings, inputsOf<double>(means, scales, rotations, opacities, sh), dout, gr);
  } else {
    raster::OutputGrads<float> dout{g_color.data_ptr<float>(), g_depth.defined() ? g_depth.data_ptr<float>() : nullptr,
                                    g_alpha.defined() ? g_alpha.data_ptr<float>() : nullptr};
    raster::GaussianGrads<float> gr{d_means.data_ptr<float>(), d_scales.data_ptr<float>(), d_rot.data_ptr<float>(),
                                    d_op.data_ptr<float>(), d_sh.data_ptr<float>(), d_m2d.data_ptr<float>()};
    raster::backwardCpu<float>(camera, settings, inputsOf<float>(means, scales, rotations, opacities, sh), dout, gr);
  }
  return {d_means, d_scales, d_rot, d_op, d_sh, d_m2d, torch::Tensor(), torch::Tensor()};
}

RenderResult rasterizeGaussians(const torch::Tensor& means, const torch::Tensor& scales, const torch::Tensor& rotations,
                                const torch::Tensor& opacities, const torch::Tensor& sh, const torch::Tensor& means2d_in,
                                const raster::CameraParams& camera, const raster::RasterSettings& settings_in) {
  const std::string where = "rasterizeGaussians";
  if (!means.defined()) throwInputError(where, "means", "<undefined>", "must be a (N,3) tensor");
  const int64_t n = means.size(0);
  checkShape(means, {n, 3}, where, "means");
  checkShape(scales, {n, 3}, where, "scales");
  checkShape(rotations, {n, 4}, where, "rotations");
  checkShape(opacities, {n, 1}, where, "opacities");
  checkShape(sh, {n, -1, 3}, where, "sh");
  camera.Check();
  raster::RasterSettings settings = settings_in;
  if (settings.sh_coeffs == 0) settings.sh_coeffs = static_cast<int>(sh.size(1));
  settings.Check();
  if (settings.sh_coeffs != sh.size(1) || settings.sh_coeffs < (settings.sh_degree + 1) * (settings.sh_degree + 1))
    throwInputError(where, "settings.sh_coeffs", settings.sh_coeffs,
                    "must equal sh.size(1) = " + std::to_string(sh.size(1)) + " and be >= (sh_degree+1)^2");
  const auto dtype = means.scalar_type();
  if (dtype != torch::kFloat32 && dtype != torch::kFloat64)
    throwInputError(where, "means dtype", means.dtype(), "must be float32 or float64");
  if (means.is_cuda() && dtype != torch::kFloat32) throwInputError(where, "means dtype", means.dtype(), "must be float32 on CUDA");
  const std::pair<const char*, const torch::Tensor*> others[] = {
      {"scales", &scales}, {"rotations", &rotations}, {"opacities", &opacities}, {"sh", &sh}};
  for (const auto& [name, t] : others) {
    if (t->device() != means.device()) throwInputError(where, std::string(name) + " device", t->device(), "must match means");
    if (t->scalar_type() != dtype) throwInputError(where, std::string(name) + " dtype", t->dtype(), "must match means");
  }
  torch::Tensor means2d = means2d_in;
  if (!means2d.defined()) {
    means2d = torch::zeros({n, 2}, means.options().requires_grad(true));
  } else {
    checkShape(means2d, {n, 2}, where, "means2d");
  }
  const variable_list out = RasterizeGaussiansFunction::apply(means, scales, rotations, opacities, sh, means2d, camera, settings);
  RenderResult r;
  r.color = out[0];
  r.depth = out[1];
  r.alpha = out[2];
  r.radii = out[3];
  r.visibility = out[4];
  r.means2d = means2d;
  return r;
}

}  // namespace geogs::mapper
