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
constexpr int kSetFields = 2 + 3 + 1;   // sh_degree sh_coeffs, background (3), abs_means2d_grad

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
  v.push_back(s.abs_means2d_grad ? 1.0 : 0.0);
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
  s.abs_means2d_grad = v[kCamFields + 5] != 0.0;
}
static_assert(kCamFields + kSetFields == 26, "packParams layout");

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

#ifdef GEOGS_MAPPER_CUDA
// The CUDA forward pass: the three state buffers become uint8 tensors (saved for backward) through the
// rasterizer's BufferAlloc callbacks; returns {geometry, binning, image} and the pair count.
struct CudaState {
  torch::Tensor geometry, binning, image;
  int64_t num_rendered = 0;
};

CudaState cudaForward(const raster::CameraParams& camera, const raster::RasterSettings& settings,
                      const raster::GaussianInputs<float>& in, const raster::RenderOutputs<float>& out,
                      const torch::Device& device) {
  const c10::cuda::CUDAGuard guard(device);
  const auto byte_opt = torch::TensorOptions().dtype(torch::kUInt8).device(device);
  CudaState st{torch::empty({0}, byte_opt), torch::empty({0}, byte_opt), torch::empty({0}, byte_opt), 0};
  auto allocFor = [](torch::Tensor& buf) {
    return [&buf](size_t bytes) -> char* {
      buf.resize_({static_cast<int64_t>(bytes)});
      return reinterpret_cast<char*>(buf.data_ptr());
    };
  };
  const raster::CudaForwardState f = raster::forwardCuda(camera, settings, in, out, allocFor(st.geometry),
                                                         allocFor(st.binning), allocFor(st.image),
                                                         currentCudaStream(device));
  st.num_rendered = f.num_rendered;
  return st;
}

void cudaBackward(const raster::CameraParams& camera, const raster::RasterSettings& settings,
                  const raster::GaussianInputs<float>& in, const torch::Tensor& geometry, const torch::Tensor& binning,
                  const torch::Tensor& image, int64_t num_rendered, const raster::OutputGrads<float>& dout,
                  const raster::GaussianGrads<float>& grads, const torch::Device& device) {
  const c10::cuda::CUDAGuard guard(device);
  raster::CudaForwardState st;
  st.geometry = reinterpret_cast<const char*>(geometry.data_ptr());
  st.binning = reinterpret_cast<const char*>(binning.data_ptr());
  st.image = reinterpret_cast<const char*>(image.data_ptr());
  st.num_rendered = static_cast<int>(num_rendered);
  raster::backwardCuda(camera, settings, in, st, dout, grads, currentCudaStream(device));
}
#endif

// The means2d placeholder of a render: the caller's (shape-checked) or a new leaf with requires_grad. Only a
// handle that receives dL/dmeans2d: its values are never read (left uninitialised on CUDA).
torch::Tensor means2dHandle(const torch::Tensor& given, const torch::Tensor& means, const std::string& where) {
  const int64_t n = means.size(0);
  if (given.defined()) {
    checkShape(given, {n, 2}, where, "means2d");
    return given;
  }
  const auto opt = means.options().requires_grad(true);
  return means.is_cuda() ? torch::empty({n, 2}, opt) : torch::zeros({n, 2}, opt);
}

// {color, depth, alpha, radii, visibility} of an autograd function's outputs, with its means2d handle.
RenderResult renderResultOf(const variable_list& out, const torch::Tensor& means2d) {
  RenderResult r;
  r.color = out[0];
  r.depth = out[1];
  r.alpha = out[2];
  r.radii = out[3];
  r.visibility = out[4];
  r.means2d = means2d;
  return r;
}

/// Gradients of the three image outputs as contiguous tensors of `opt`; an undefined colour gradient
/// (the colour did not reach the loss) is zero, undefined depth / alpha gradients stay undefined (null).
std::array<torch::Tensor, 3> imageGrads(const variable_list& grad_outputs, const torch::TensorOptions& opt, int h, int w) {
  return {grad_outputs[0].defined() ? grad_outputs[0].to(opt).contiguous() : torch::zeros({3, h, w}, opt),
          grad_outputs[1].defined() ? grad_outputs[1].to(opt).contiguous() : torch::Tensor(),
          grad_outputs[2].defined() ? grad_outputs[2].to(opt).contiguous() : torch::Tensor()};
}

template <typename T>
raster::OutputGrads<T> outputGradsOf(const std::array<torch::Tensor, 3>& g) {
  return {g[0].data_ptr<T>(), g[1].defined() ? g[1].data_ptr<T>() : nullptr, g[2].defined() ? g[2].data_ptr<T>() : nullptr};
}

#ifdef GEOGS_MAPPER_CUDA
raster::GaussianInputs<float> rawInputsOf(const std::array<torch::Tensor, 6>& raw) {
  raster::GaussianInputs<float> in = inputsOf<float>(raw[0], raw[1], raw[2], raw[3], raw[4]);
  in.raw_parameters = true;
  in.sh_rest = raw[5].numel() ? raw[5].data_ptr<float>() : nullptr;
  return in;
}

// Forward of the raw-parameter render into fresh output tensors; `raw` must be contiguous.
struct RawForward {
  torch::Tensor color, depth, alpha, radii;
  CudaState state;
};
RawForward rawForward(const std::array<torch::Tensor, 6>& raw, const raster::CameraParams& camera,
                      const raster::RasterSettings& settings) {
  const int64_t n = raw[0].size(0);
  const int h = camera.height, w = camera.width;
  const auto opt = raw[0].options();
  RawForward f;
  f.color = torch::empty({3, h, w}, opt);
  f.depth = torch::empty({1, h, w}, opt);
  f.alpha = torch::empty({1, h, w}, opt);
  f.radii = torch::empty({n}, opt.dtype(torch::kInt32));
  const raster::RenderOutputs<float> out{f.color.data_ptr<float>(), f.depth.data_ptr<float>(), f.alpha.data_ptr<float>(),
                                         f.radii.data_ptr<int32_t>()};
  f.state = cudaForward(camera, settings, rawInputsOf(raw), out, raw[0].device());
  return f;
}

// Gradients of the six raw tensors and of means2d. Every entry is written by the kernel (see
// RasterizeGaussiansFunction::backward), so the buffers are not cleared.
std::array<torch::Tensor, 7> rawBackward(const std::array<torch::Tensor, 6>& raw, const raster::CameraParams& camera,
                                         const raster::RasterSettings& settings, const CudaState& state,
                                         const std::array<torch::Tensor, 3>& g_images) {
  const int64_t n = raw[0].size(0);
  const auto opt = raw[0].options();
  std::array<torch::Tensor, 7> d = {torch::empty({n, 3}, opt), torch::empty({n, 3}, opt), torch::empty({n, 4}, opt),
                                    torch::empty({n, 1}, opt), torch::empty(raw[4].sizes(), opt),
                                    torch::empty(raw[5].sizes(), opt), torch::empty({n, 2}, opt)};
  raster::GaussianGrads<float> gr{d[0].data_ptr<float>(), d[1].data_ptr<float>(), d[2].data_ptr<float>(),
                                  d[3].data_ptr<float>(), d[4].data_ptr<float>(), d[6].data_ptr<float>()};
  gr.dL_dsh_rest = raw[5].numel() ? d[5].data_ptr<float>() : nullptr;
  cudaBackward(camera, settings, rawInputsOf(raw), state.geometry, state.binning, state.image, state.num_rendered,
               outputGradsOf<float>(g_images), gr, raw[0].device());
  return d;
}
#endif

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
  // The CUDA preprocess writes every radius (0 when culled); the CPU reference expects zeros.
  torch::Tensor radii = means.is_cuda() ? torch::empty({n}, opt.dtype(torch::kInt32)) : torch::zeros({n}, opt.dtype(torch::kInt32));
  ctx->saved_data["params"] = packParams(camera, settings);

  if (means.is_cuda()) {
#ifdef GEOGS_MAPPER_CUDA
    raster::RenderOutputs<float> out{color.data_ptr<float>(), depth.data_ptr<float>(), alpha.data_ptr<float>(),
                                     radii.data_ptr<int32_t>()};
    const CudaState st = cudaForward(camera, settings, inputsOf<float>(means, scales, rotations, opacities, sh), out,
                                     means.device());
    ctx->saved_data["num_rendered"] = st.num_rendered;
    ctx->save_for_backward({means, scales, rotations, opacities, sh, st.geometry, st.binning, st.image});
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

  const std::array<torch::Tensor, 3> g_images = imageGrads(grad_outputs, opt, h, w);

  // The CUDA per-Gaussian kernel writes every entry of every gradient (zeros for culled Gaussians and
  // unused SH rows; it accumulates only in its own scratch), so on CUDA the buffers need no clearing:
  // six memset launches fewer per iteration. The CPU reference gets zeroed buffers.
  auto grad_buffer = [&](torch::IntArrayRef shape) {
    return means.is_cuda() ? torch::empty(shape, opt) : torch::zeros(shape, opt);
  };
  torch::Tensor d_means = grad_buffer({n, 3}), d_scales = grad_buffer({n, 3}), d_rot = grad_buffer({n, 4}),
                d_op = grad_buffer({n, 1}), d_sh = grad_buffer(sh.sizes()), d_m2d = grad_buffer({n, 2});

  if (means.is_cuda()) {
#ifdef GEOGS_MAPPER_CUDA
    raster::GaussianGrads<float> gr{d_means.data_ptr<float>(), d_scales.data_ptr<float>(), d_rot.data_ptr<float>(),
                                    d_op.data_ptr<float>(), d_sh.data_ptr<float>(), d_m2d.data_ptr<float>()};
    cudaBackward(camera, settings, inputsOf<float>(means, scales, rotations, opacities, sh), saved[5], saved[6], saved[7],
                 ctx->saved_data["num_rendered"].toInt(), outputGradsOf<float>(g_images), gr, means.device());
#else
    throwInputError("RasterizeGaussiansFunction::backward", "device", means.device(), "needs a build with GEOGS_MAPPER_CUDA");
#endif
  } else if (means.scalar_type() == torch::kFloat64) {
    const raster::OutputGrads<double> dout = outputGradsOf<double>(g_images);
    raster::GaussianGrads<double> gr{d_means.data_ptr<double>(), d_scales.data_ptr<double>(), d_rot.data_ptr<double>(),
                                     d_op.data_ptr<double>(), d_sh.data_ptr<double>(), d_m2d.data_ptr<double>()};
    raster::backwardCpu<double>(camera, settings, inputsOf<double>(means, scales, rotations, opacities, sh), dout, gr);
  } else {
    const raster::OutputGrads<float> dout = outputGradsOf<float>(g_images);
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
  const torch::Tensor means2d = means2dHandle(means2d_in, means, where);
  return renderResultOf(RasterizeGaussiansFunction::apply(means, scales, rotations, opacities, sh, means2d, camera, settings),
                        means2d);
}

variable_list RasterizeRawGaussiansFunction::forward(AutogradContext* ctx, torch::Tensor means, torch::Tensor log_scales,
                                                     torch::Tensor rotations, torch::Tensor opacity_logits,
                                                     torch::Tensor features_dc, torch::Tensor features_rest,
                                                     torch::Tensor means2d, const raster::CameraParams& camera,
                                                     const raster::RasterSettings& settings) {
  (void)means2d;  // only a handle whose gradient receives dL/dmeans2d
#ifdef GEOGS_MAPPER_CUDA
  const std::array<torch::Tensor, 6> raw = {means.contiguous(),          log_scales.contiguous(),
                                            rotations.contiguous(),      opacity_logits.contiguous(),
                                            features_dc.contiguous(),    features_rest.contiguous()};
  const RawForward f = rawForward(raw, camera, settings);
  ctx->saved_data["params"] = packParams(camera, settings);
  ctx->saved_data["num_rendered"] = f.state.num_rendered;
  ctx->save_for_backward({raw[0], raw[1], raw[2], raw[3], raw[4], raw[5], f.state.geometry, f.state.binning, f.state.image});
  torch::Tensor visibility = f.radii > 0;
  ctx->mark_non_differentiable({f.radii, visibility});
  return {f.color, f.depth, f.alpha, f.radii, visibility};
#else
  (void)ctx, (void)log_scales, (void)rotations, (void)opacity_logits, (void)features_dc, (void)features_rest,
      (void)camera, (void)settings;
  throwInputError("RasterizeRawGaussiansFunction", "device", means.device(), "needs a build with GEOGS_MAPPER_CUDA");
#endif
}

variable_list RasterizeRawGaussiansFunction::backward(AutogradContext* ctx, variable_list grad_outputs) {
#ifdef GEOGS_MAPPER_CUDA
  raster::CameraParams camera;
  raster::RasterSettings settings;
  unpackParams(ctx->saved_data["params"].toTensor(), camera, settings);
  const variable_list saved = ctx->get_saved_variables();
  const std::array<torch::Tensor, 6> raw = {saved[0], saved[1], saved[2], saved[3], saved[4], saved[5]};
  const CudaState state{saved[6], saved[7], saved[8], ctx->saved_data["num_rendered"].toInt()};
  const std::array<torch::Tensor, 7> d =
      rawBackward(raw, camera, settings, state, imageGrads(grad_outputs, raw[0].options(), camera.height, camera.width));
  return {d[0], d[1], d[2], d[3], d[4], d[5], d[6], torch::Tensor(), torch::Tensor()};
#else
  (void)ctx, (void)grad_outputs;
  throwInputError("RasterizeRawGaussiansFunction::backward", "build", "CPU only", "needs GEOGS_MAPPER_CUDA");
#endif
}

namespace {
// Checks the raw tensors (shapes, CUDA, float32) and the camera; returns the settings with sh_coeffs set.
raster::RasterSettings checkRawInputs(const std::string& where, const torch::Tensor& means, const torch::Tensor& log_scales,
                                      const torch::Tensor& rotations, const torch::Tensor& opacity_logits,
                                      const torch::Tensor& features_dc, const torch::Tensor& features_rest,
                                      const raster::CameraParams& camera, const raster::RasterSettings& settings_in) {
  if (!means.defined()) throwInputError(where, "means", "<undefined>", "must be a (N,3) tensor");
  const int64_t n = means.size(0);
  checkShape(means, {n, 3}, where, "means");
  checkShape(log_scales, {n, 3}, where, "log_scales");
  checkShape(rotations, {n, 4}, where, "rotations");
  checkShape(opacity_logits, {n, 1}, where, "opacity_logits");
  checkShape(features_dc, {n, 1, 3}, where, "features_dc");
  checkShape(features_rest, {n, -1, 3}, where, "features_rest");
  if (!means.is_cuda()) throwInputError(where, "means device", means.device(), "must be CUDA (the CPU takes rasterizeGaussians)");
  if (means.scalar_type() != torch::kFloat32) throwInputError(where, "means dtype", means.dtype(), "must be float32");
  const std::pair<const char*, const torch::Tensor*> others[] = {{"log_scales", &log_scales},
                                                                 {"rotations", &rotations},
                                                                 {"opacity_logits", &opacity_logits},
                                                                 {"features_dc", &features_dc},
                                                                 {"features_rest", &features_rest}};
  for (const auto& [name, t] : others) {
    if (t->device() != means.device()) throwInputError(where, std::string(name) + " device", t->device(), "must match means");
    if (t->scalar_type() != torch::kFloat32) throwInputError(where, std::string(name) + " dtype", t->dtype(), "must be float32");
  }
  camera.Check();
  raster::RasterSettings settings = settings_in;
  settings.sh_coeffs = static_cast<int>(1 + features_rest.size(1));
  settings.Check();
  return settings;
}
}  // namespace

RenderResult rasterizeRawGaussians(const torch::Tensor& means, const torch::Tensor& log_scales,
                                   const torch::Tensor& rotations, const torch::Tensor& opacity_logits,
                                   const torch::Tensor& features_dc, const torch::Tensor& features_rest,
                                   const torch::Tensor& means2d_in, const raster::CameraParams& camera,
                                   const raster::RasterSettings& settings_in) {
  const raster::RasterSettings settings = checkRawInputs("rasterizeRawGaussians", means, log_scales, rotations,
                                                         opacity_logits, features_dc, features_rest, camera, settings_in);
  const torch::Tensor means2d = means2dHandle(means2d_in, means, "rasterizeRawGaussians");
  return renderResultOf(RasterizeRawGaussiansFunction::apply(means, log_scales, rotations, opacity_logits, features_dc,
                                                             features_rest, means2d, camera, settings),
                        means2d);
}

RawRenderPass::RawRenderPass(const std::array<torch::Tensor, 6>& raw, const raster::CameraParams& camera,
                             const raster::RasterSettings& settings)
    : camera_(camera) {
  settings_ = checkRawInputs("RawRenderPass", raw[0], raw[1], raw[2], raw[3], raw[4], raw[5], camera, settings);
#ifdef GEOGS_MAPPER_CUDA
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < raw.size(); ++i) raw_[i] = raw[i].detach().contiguous();
  RawForward f = rawForward(raw_, camera_, settings_);
  color = f.color;
  depth = f.depth;
  alpha = f.alpha;
  radii = f.radii;
  visibility = radii > 0;
  geometry_ = f.state.geometry;
  binning_ = f.state.binning;
  image_ = f.state.image;
  num_rendered_ = f.state.num_rendered;
#else
  throwInputError("RawRenderPass", "build", "CPU only", "needs GEOGS_MAPPER_CUDA");
#endif
}

std::array<torch::Tensor, 7> RawRenderPass::backward(const torch::Tensor& dL_dcolor, const torch::Tensor& dL_ddepth) const {
  checkShape(dL_dcolor, {3, camera_.height, camera_.width}, "RawRenderPass::backward", "dL_dcolor");
  if (dL_ddepth.defined()) checkShape(dL_ddepth, {1, camera_.height, camera_.width}, "RawRenderPass::backward", "dL_ddepth");
#ifdef GEOGS_MAPPER_CUDA
  torch::NoGradGuard no_grad;
  const auto opt = raw_[0].options();
  const std::array<torch::Tensor, 3> g_images = {dL_dcolor.to(opt).contiguous(),
                                                 dL_ddepth.defined() ? dL_ddepth.to(opt).contiguous() : torch::Tensor(),
                                                 torch::Tensor()};
  return rawBackward(raw_, camera_, settings_, CudaState{geometry_, binning_, image_, num_rendered_}, g_images);
#else
  throwInputError("RawRenderPass::backward", "build", "CPU only", "needs GEOGS_MAPPER_CUDA");
#endif
}

}  // namespace geogs::mapper
