// evaluate_rendering: full-trajectory rendering evaluation of a finished run, as the Photo-SLAM
// evaluation toolkit does it, built in.
//
//   evaluate_rendering <output_dir> <sequence_dir> [--format tum|replica|sevenscenes] [--camera FILE]
//       [--association FILE] [--lpips FILE] [--strips N] [--stride S] [--background black|white]
//       [--device cpu|cuda] [--max-dt SECONDS]
//
// Renders <output_dir>/map.ply at EVERY pose of <output_dir>/CameraTrajectory_TUM.txt (not only
// keyframes), associates each pose with the dataset frame by timestamp (|dt| < max-dt, the TUM
// tools' greedy association), and compares the render with that frame (a run whose mapper refined its
// keyframe poses is rendered at MapperTrajectory_TUM.txt, the same frames with those corrections; --trajectory): PSNR, SSIM (11x11 Gaussian
// window, sigma 1.5) and, only with --lpips, LPIPS from a TorchScript module called as
// module(x, y) with x, y of shape (1, 3, H, W) scaled to [-1, 1] (the LPIPS package's convention);
// without it LPIPS is reported as not computed. Distorted datasets (TUM fr1/fr3) are undistorted
// first, as the mapper trained on undistorted keyframes.
//
// Writes into <output_dir>/eval/: per_frame.csv, summary.json, psnr_along_trajectory.png,
// trajectory_topdown.png (the estimate rigidly aligned to ground truth, as for the ATE) and
// strip_<timestamp>.png (ground truth | render | residual heat map) for a few frames. Frames that
// are keyframes are marked, so the held-out (non-keyframe) PSNR is reported separately.
// The last stdout line is a JSON object with frames, psnr, ssim (and lpips, keyframe split, ATE).
#include <torch/script.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/atomic_file.h"
#include "core/command_line.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/trajectory_eval.h"
#include "core/trajectory_io.h"
#include "datasets/sequence.h"
#include "gaussian_mapper/keyframe_store.h"
#include "gaussian_mapper/ply_io.h"
#include "system/gt_feeder.h"
#include "system/image_metrics.h"
#include "system/map_render.h"
#include "system/plots.h"

namespace fs = std::filesystem;
using namespace geogs;
using namespace geogs::system;

namespace {

struct EvalArgs {
  std::string output_dir, sequence_dir;
  std::string format;       ///< empty: from summary.json
  std::string camera;       ///< empty: summary.json's camera_yaml, else the dataset default
  std::string association;
  std::string lpips;
  int strips = 4;           ///< side-by-side strips for this many evenly spaced frames
  int stride = 1;           ///< evaluate every stride-th pose (1 = every pose, the protocol)
  std::string background = "black";
  std::string device = "cpu";
  double max_dt = 0.02;     ///< association threshold (s): the TUM tools' default
  /// Size the frames are scored at, a fraction of the input: 1 (the protocol, and Photo-SLAM's: every run scored at
  /// the sensor's size whatever it trained at), or 0.5 / 0.25, the frames box-downsampled exactly as the mapper
  /// makes its training targets at that training.resolution_scale, to score a map against what it trained on.
  double resolution_scale = 1.0;
  std::string eval_subdir = "eval";  ///< folder under OUTPUT_DIR for the CSV, plots, strips and summary.json
  /// Poses the map is rendered at: camera = CameraTrajectory_TUM.txt; mapper = MapperTrajectory_TUM.txt (the same
  /// frames with the mapper's keyframe pose corrections, written by runs with optimization.pose_refinement);
  /// auto = mapper when the run wrote it. The ATE is always CameraTrajectory_TUM.txt's.
  std::string trajectory = "auto";
  /// Residual that saturates the heat map: a mean absolute error of 0.25 (a quarter of the range)
  /// per pixel; large enough that typical errors (0.01-0.1) use most of the colour scale.
  double heat_max = 0.25;
};

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string fmtTs(double t) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.6f", t);
  return buf;
}

double mean(const std::vector<double>& v) {
  if (v.empty()) return std::nan("");
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

// LPIPS through a TorchScript module: module(x, y) -> distance, inputs (1,3,H,W) in [-1, 1].
double lpipsDistance(torch::jit::script::Module& module, const ImageF& a, const ImageF& b, torch::Device device) {
  auto toTensor = [&](const ImageF& im) {
    torch::Tensor t = torch::from_blob(const_cast<float*>(im.data()), {im.height(), im.width(), 3}, torch::kFloat)
                          .clone().permute({2, 0, 1}).unsqueeze(0).to(device);
    return t * 2.0 - 1.0;
  };
  torch::NoGradGuard no_grad;
  const torch::Tensor d = module.forward({toTensor(a), toTensor(b)}).toTensor();
  return d.mean().item<double>();
}

int run(const EvalArgs& args) {
  const fs::path out(args.output_dir);
  if (args.eval_subdir.empty() || args.eval_subdir.find('/') != std::string::npos || args.eval_subdir == "." ||
      args.eval_subdir == "..")
    throwInputError("command line", "--eval-subdir", args.eval_subdir, "must be one folder name under OUTPUT_DIR");
  const fs::path eval_dir = out / args.eval_subdir;
  if (!fs::is_directory(out)) throwInputError(args.output_dir, "output_dir", args.output_dir, "is not a directory (the run's output folder)");
  for (const char* needed : {"map.ply", "CameraTrajectory_TUM.txt"})
    if (!fs::exists(out / needed))
      throwInputError((out / needed).string(), "missing: evaluate_rendering needs a finished run's output folder");
  const std::string summary_text = readFile((out / "summary.json").string());
  std::string format = args.format;
  if (format.empty()) {
    auto f = jsonStringField(summary_text, "dataset");
    if (!f) throwInputError((out / "summary.json").string(), "dataset", "(missing)", "give --format tum|replica|sevenscenes");
    format = *f;
  }
  std::string camera = args.camera;
  if (camera.empty()) {
    if (auto c = jsonStringField(summary_text, "camera_yaml"); c && fs::exists(*c)) camera = *c;
  }
  SequenceOptions so;
  so.camera_file = camera;
  so.association_file = args.association;
  const std::unique_ptr<Sequence> seq = openSequence(format, args.sequence_dir, so);

  const int factor = static_cast<int>(std::lround(1.0 / args.resolution_scale));
  if (!(factor == 1 || factor == 2 || factor == 4) || std::abs(1.0 / factor - args.resolution_scale) > 1e-9)
    throwInputError("command line", "--resolution-scale", args.resolution_scale, "must be 1, 0.5 or 0.25");
  const torch::Device device = parseTorchDevice(args.device, "--device");
  const mapper::GaussianModel model = mapper::loadPly((out / "map.ply").string(), device);
  const Trajectory est = readTumTrajectory((out / "CameraTrajectory_TUM.txt").string());
  const fs::path mapper_traj_path = out / "MapperTrajectory_TUM.txt";
  const bool use_mapper = args.trajectory == "mapper" || (args.trajectory == "auto" && fs::exists(mapper_traj_path));
  if (use_mapper && !fs::exists(mapper_traj_path))
    throwInputError(mapper_traj_path.string(), "missing: --trajectory mapper needs a run with optimization.pose_refinement");
  const Trajectory render_poses = use_mapper ? readTumTrajectory(mapper_traj_path.string()) : est;
  if (render_poses.size() != est.size())
    throwInputError(mapper_traj_path.string(), "poses", render_poses.size(),
                    "must be one per pose of CameraTrajectory_TUM.txt (" + std::to_string(est.size()) + ")");
  for (size_t i = 0; i < est.size(); ++i)
    if (std::abs(render_poses[i].timestamp - est[i].timestamp) > 1e-6)
      throwInputError(mapper_traj_path.string(), "timestamp of pose " + std::to_string(i), render_poses[i].timestamp,
                      "must equal CameraTrajectory_TUM.txt's (" + fmtTs(est[i].timestamp) + ")");
  std::set<std::string> keyframe_ts;
  if (fs::exists(out / "KeyFrameTrajectory_TUM.txt"))
    for (const auto& p : readTumTrajectory((out / "KeyFrameTrajectory_TUM.txt").string())) keyframe_ts.insert(fmtTs(p.timestamp));

  std::optional<torch::jit::script::Module> lpips;
  if (!args.lpips.empty()) {
    try {
      lpips = torch::jit::load(args.lpips, device);
      lpips->eval();
    } catch (const c10::Error& e) {
      throwInputError(args.lpips, std::string("cannot load TorchScript LPIPS module: ") + e.what_without_backtrace());
    }
  }

  std::vector<double> est_ts;
  for (const auto& p : est) est_ts.push_back(p.timestamp);
  const auto matches = associateTimestamps(est_ts, seq->timestamps(), args.max_dt);
  if (matches.empty())
    throwInputError((out / "CameraTrajectory_TUM.txt").string(), "no pose associates with a frame of " + args.sequence_dir +
                                                                     " within " + std::to_string(args.max_dt) + " s");
  fs::create_directories(eval_dir);
  MapRenderOptions ro;
  ro.white_background = args.background == "white";

  // Frames for the side-by-side strips: evenly spaced over the evaluated poses.
  std::vector<size_t> eval_idx;
  for (size_t m = 0; m < matches.size(); m += static_cast<size_t>(args.stride)) eval_idx.push_back(m);
  std::set<size_t> strip_at;
  for (int s = 0; s < args.strips && !eval_idx.empty(); ++s)
    strip_at.insert(eval_idx[std::min(eval_idx.size() - 1, static_cast<size_t>((s + 0.5) * eval_idx.size() / args.strips))]);

  std::ostringstream csv;  // written atomically once complete
  csv << "frame_index,timestamp,keyframe,psnr,ssim,lpips,psnr_exposure_fit,gain_r,gain_g,gain_b\n";
  std::vector<double> psnrs, ssims, lpipss, psnr_kf, psnr_nonkf, ssim_nonkf, xs, psnrs_fit;
  DepthSplitError by_depth;  // where the sensor's depth is valid vs holes (pooled over the evaluated frames)
  PinholeIntrinsics intrinsics_u;
  for (size_t m : eval_idx) {
    const auto [ei, fi] = matches[m];
    Frame frame = seq->frame(fi);
    // Depth goes through the same undistortion as colour: it only splits the error by valid / invalid depth.
    intrinsics_u = undistortRgbd(seq->intrinsics(), frame.rgb, frame.depth);
    ImageF gt = toFloat01(frame.rgb);
    if (factor > 1) {  // the mapper's training view at this scale: box-filtered frame, intrinsics scaled by 1 / factor
      gt = boxDownsample(gt, factor);
      if (!frame.depth.empty()) frame.depth = boxDownsampleDepth(frame.depth, factor);
      intrinsics_u = mapper::downsampleIntrinsics(intrinsics_u, factor);
    }
    const ImageF render = renderMap(model, render_poses[ei].T_world_cam.inverse(), intrinsics_u, ro);
    const double p = psnr(render, gt), s = ssim(render, gt);
    if (!frame.depth.empty()) by_depth.add(render, gt, frame.depth);
    const bool is_kf = keyframe_ts.count(fmtTs(est[ei].timestamp)) > 0;
    psnrs.push_back(p);
    ssims.push_back(s);
    xs.push_back(static_cast<double>(fi));
    (is_kf ? psnr_kf : psnr_nonkf).push_back(p);
    if (!is_kf) ssim_nonkf.push_back(s);
    csv << fi << ',' << fmtTs(frame.timestamp) << ',' << (is_kf ? 1 : 0) << ',' << p << ',' << s << ',';
    if (lpips) {
      const double l = lpipsDistance(*lpips, render, gt, device);
      lpipss.push_back(l);
      csv << l;
    }
    // Diagnostic, not the protocol: the PSNR left once one per-channel gain and bias (a camera's exposure and
    // white balance) is fitted to this frame, and the gain, which shows exposure drift along the trajectory.
    const AffineColourFit fit = fitAffineColour(render, gt);
    const double p_fit = psnrOfMse(fit.mse);
    psnrs_fit.push_back(p_fit);
    csv << ',' << p_fit << ',' << fit.gain[0] << ',' << fit.gain[1] << ',' << fit.gain[2] << '\n';
    if (strip_at.count(m)) {
      const ImageRGB8 strip = hconcat({factor > 1 ? toRgb8(gt) : frame.rgb, toRgb8(render), heatMap(absResidual(render, gt), args.heat_max)});
      Canvas c(strip);
      char label[128];
      std::snprintf(label, sizeof(label), "GT | RENDER | RESIDUAL (0-%.2f)   PSNR %.2f DB", args.heat_max, p);
      c.fillRect(0, 0, Canvas::textWidth(label, 2) + 8, 20, {0, 0, 0});
      c.text(4, 3, label, {255, 255, 255}, 2);
      writePNG((eval_dir / ("strip_" + fmtTs(frame.timestamp) + ".png")).string(), c.image());
    }
  }
  {
    const std::string text = csv.str();
    writeFileAtomically((eval_dir / "per_frame.csv").string(), [&](std::ostream& o) { o << text; });
  }

  // Plots.
  LinePlotOptions lp;
  lp.title = "PSNR ALONG THE TRAJECTORY";
  lp.x_label = "FRAME";
  lp.y_label = "PSNR (DB)";
  lp.reference_y = mean(psnrs);
  writePNG((eval_dir / "psnr_along_trajectory.png").string(), linePlot(xs, psnrs, lp));
  std::optional<TrajectoryEvalResult> ate;
  std::vector<Eigen::Vector3d> est_pos, gt_pos;
  if (seq->hasGroundTruth()) {
    try {
      ate = evaluateTrajectory(seq->groundTruth(), est);
    } catch (const InputError& e) {
      std::cerr << "ATE / aligned path not computed: " << e.what() << "\n";
    }
  }
  if (ate) {
    const Trajectory gt = seq->groundTruth();
    for (const auto& [gi, ei] : ate->matches) {
      gt_pos.push_back(gt[gi].T_world_cam.translation());
      est_pos.push_back(ate->alignment.apply(est[ei].T_world_cam.translation()));
    }
  } else {
    for (const auto& p : est) est_pos.push_back(p.T_world_cam.translation());
  }
  writePNG((eval_dir / "trajectory_topdown.png").string(),
           topDownPlot(est_pos, gt_pos, ate ? "ESTIMATED VS GROUND TRUTH (ALIGNED)" : "ESTIMATED (NO GROUND TRUTH)"));

  // Summary.
  const double psnr_mean = mean(psnrs), ssim_mean = mean(ssims);
  JsonWriter w(true);
  auto fill = [&](JsonWriter& j) {
    j.beginObject().field("frames", static_cast<int64_t>(psnrs.size())).field("psnr", psnr_mean).field("ssim", ssim_mean);
    j.key("lpips");
    if (lpips) j.value(mean(lpipss)); else j.null();
    j.field("lpips_computed", lpips.has_value());
    j.field("keyframes", static_cast<int64_t>(psnr_kf.size())).field("psnr_keyframes", mean(psnr_kf));
    j.field("non_keyframes", static_cast<int64_t>(psnr_nonkf.size())).field("psnr_non_keyframes", mean(psnr_nonkf));
    j.field("ssim_non_keyframes", mean(ssim_nonkf));
    j.field("psnr_exposure_fit", mean(psnrs_fit));  // diagnostic: after a per-frame gain and bias per channel
    j.field("gaussians", static_cast<int64_t>(model.size()));
    // Pooled PSNR where the frame's depth is valid / invalid (null when there is no pixel of that kind).
    for (const auto& [name, v] : {std::pair<const char*, double>{"psnr_valid_depth", by_depth.psnrValid()},
                                  {"psnr_invalid_depth", by_depth.psnrInvalid()}}) {
      j.key(name);
      if (std::isfinite(v)) j.value(v); else j.null();
    }
    j.field("invalid_depth_fraction", by_depth.invalidFraction());
    j.key("ate_rmse_m");
    if (ate) j.value(ate->ate.rmse); else j.null();
    j.field("resolution_scale", args.resolution_scale).field("width", static_cast<int64_t>(intrinsics_u.width));
    j.field("height", static_cast<int64_t>(intrinsics_u.height));
    j.field("stride", args.stride).field("poses_in_trajectory", static_cast<int64_t>(est.size()));
    j.field("rendered_at", std::string(use_mapper ? "MapperTrajectory_TUM.txt" : "CameraTrajectory_TUM.txt"));
    j.field("poses_associated", static_cast<int64_t>(matches.size()));
    j.endObject();
  };
  fill(w);
  writeFileAtomically((eval_dir / "summary.json").string(), [&](std::ostream& o) { o << w.str() << '\n'; });

  std::printf("evaluated %zu of %zu poses (%zu associated with frames), %lld Gaussians\n", psnrs.size(), est.size(),
              matches.size(), static_cast<long long>(model.size()));
  std::printf("PSNR %.3f dB  SSIM %.4f  (keyframes: %zu, PSNR %.3f; held-out non-keyframes: %zu, PSNR %.3f)\n", psnr_mean,
              ssim_mean, psnr_kf.size(), mean(psnr_kf), psnr_nonkf.size(), mean(psnr_nonkf));
  std::printf("PSNR where depth is valid %.3f dB, where it is missing %.3f dB (%.1f %% of the pixels)\n",
              by_depth.psnrValid(), by_depth.psnrInvalid(), 100.0 * by_depth.invalidFraction());
  if (lpips) std::printf("LPIPS %.4f\n", mean(lpipss));
  else std::printf("LPIPS not computed (pass --lpips <TorchScript module>)\n");
  if (ate) std::printf("ATE RMSE %.4f m over %zu poses\n", ate->ate.rmse, ate->matches.size());
  std::printf("per-frame CSV, plots and strips in %s\n", eval_dir.string().c_str());
  JsonWriter line(false);
  fill(line);
  std::printf("%s\n", line.str().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  EvalArgs a;
  CLI::App app{"Full-trajectory rendering evaluation of a finished run (as the Photo-SLAM evaluation toolkit): the map "
               "rendered at every pose, PSNR / SSIM (and LPIPS with --lpips) against the dataset's frames"};
  app.add_option("OUTPUT_DIR", a.output_dir, "the run's output directory (map.ply, CameraTrajectory_TUM.txt)")
      ->required();
  app.add_option("SEQUENCE_DIR", a.sequence_dir, "the dataset sequence")->required();
  app.add_option("--format", a.format, "tum, replica or sevenscenes (default: summary.json's dataset)");
  app.add_option("--camera", a.camera, "camera file (default: summary.json's camera_yaml, else the dataset's)");
  app.add_option("--association", a.association, "TUM association file");
  app.add_option("--lpips", a.lpips, "TorchScript LPIPS module, called as module(x, y) on (1, 3, H, W) in [-1, 1]");
  app.add_option("--strips", a.strips, "side-by-side strips for this many evenly spaced frames")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--stride", a.stride, "evaluate every stride-th pose (1: every pose, the protocol)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--background", a.background, "black or white")
      ->capture_default_str()
      ->check(CLI::IsMember({"black", "white"}));
  app.add_option("--device", a.device, "cpu or cuda")->capture_default_str();
  app.add_option("--resolution-scale", a.resolution_scale,
                 "score at this fraction of the input size: 1 (the protocol), or 0.5 / 0.25, the frames box-downsampled "
                 "as the mapper's training targets at that training.resolution_scale")
      ->capture_default_str();
  app.add_option("--eval-subdir", a.eval_subdir, "folder under OUTPUT_DIR for the CSV, plots, strips and summary.json")
      ->capture_default_str();
  app.add_option("--trajectory", a.trajectory,
                 "poses to render at: camera (CameraTrajectory_TUM.txt), mapper (MapperTrajectory_TUM.txt: with the "
                 "mapper's keyframe pose corrections), auto (mapper when the run wrote it)")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "camera", "mapper"}));
  app.add_option("--max-dt", a.max_dt, "association threshold in seconds (the TUM tools' default)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber & geogs::kFinite);
  if (const auto rc = parseCommandLine(app, argc, argv)) return *rc;
  try {
    return run(a);
  } catch (const InputError& e) {
    std::cerr << "evaluate_rendering: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "evaluate_rendering: error: " << e.what() << "\n";
    return 1;
  }
}
