// Adam (Kingma & Ba 2015) written on plain torch ops, with row-edit operations that keep the
// optimizer state aligned with per-Gaussian parameters when Gaussians are added, cloned, split or
// removed (3DGS's cat_tensors_to_optimizer / _prune_optimizer, without touching libtorch's
// optimizer-state internals, which changed between libtorch 1.13 and 2.x).
//
// Update of parameter p with gradient g at step t (per group, t counts that group's steps):
//   m_t = beta1 m_{t-1} + (1 - beta1) g
//   v_t = beta2 v_{t-1} + (1 - beta2) g^2
//   p  -= lr * (m_t / (1 - beta1^t)) / (sqrt(v_t / (1 - beta2^t)) + eps)
// which is torch::optim::Adam's update (eps added after the bias-corrected square root).
//
// Sparse (visibility-masked) mode: step(visible) with AdamOptions::sparse_visibility = true updates
// only the rows (dim 0 = Gaussian) whose `visible` flag is set: their moments and values change,
// invisible rows keep moments and values unchanged, as the SparseGaussianAdam of the current 3DGS
// code base (from Taming 3DGS) does. Photo-SLAM itself steps a dense torch::optim::Adam, so the
// default is off. The step count is per group, so bias correction is the group's global one.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <vector>

namespace geogs::mapper {

struct AdamOptions {
  double beta1 = 0.9;     ///< first-moment decay, [0, 1)  (Kingma & Ba default)
  double beta2 = 0.999;   ///< second-moment decay, [0, 1) (Kingma & Ba default)
  double eps = 1e-15;     ///< > 0; 3DGS uses 1e-15 (not 1e-8) so tiny colour/opacity grads still move
  /// If true, step(visible) leaves rows with visible == false untouched (sparse Adam). If false
  /// the mask is ignored and every row is updated (dense Adam, torch::optim::Adam semantics).
  bool sparse_visibility = false;
  /// On CUDA (float32 params, a build with the CUDA kernels) every group's step runs as ONE fused
  /// kernel launch (raster::adamStepGroupsCuda) instead of ~7 torch ops per group; the update is the
  /// same formula. false: the torch ops everywhere (the reference the gpu test compares with).
  bool fused_cuda = true;
  /// Throws geogs::InputError naming the field, value and rule.
  void Check() const;
};

class Adam {
 public:
  struct Group {
    std::string name;
    torch::Tensor param;       ///< the leaf tensor being optimised (requires_grad)
    double lr = 0.0;
    torch::Tensor exp_avg;     ///< m, same shape/dtype/device as param
    torch::Tensor exp_avg_sq;  ///< v, same shape/dtype/device as param
    int64_t step = 0;          ///< number of step() calls that updated this group
  };

  explicit Adam(AdamOptions options = {});

  /// Adds a parameter group; returns its index. `param` must be a defined floating tensor; moments
  /// start at zero. Throws InputError on an undefined param or a negative / non-finite lr.
  int addGroup(const std::string& name, const torch::Tensor& param, double lr);

  int numGroups() const { return static_cast<int>(groups_.size()); }
  const Group& group(int g) const;
  /// Index of the group called `name`; throws InputError if absent.
  int groupIndex(const std::string& name) const;
  void setLearningRate(int g, double lr);
  double learningRate(int g) const { return group(g).lr; }
  const AdamOptions& options() const { return options_; }

  /// One Adam step for every group whose param has a defined grad (groups without grad are
  /// skipped and their step count is not advanced, as torch::optim::Adam does). `visible` (bool,
  /// size = dim 0 of the params) restricts the update to visible rows when
  /// options().sparse_visibility; it is ignored otherwise and may be undefined. No host sync.
  void step(const torch::Tensor& visible = torch::Tensor());

  /// Sets every param's grad to undefined (set_to_none semantics).
  void zeroGrad();

  // ---- Row edits (dim 0 = Gaussian). Each replaces the group's bound param by `new_param` -----
  /// new_param = cat(old_param, extra rows): moments get zero rows appended. Checks that
  /// new_param has old rows + k rows and the same trailing shape.
  void appendRows(int g, const torch::Tensor& new_param);
  /// new_param = old_param[keep]: moments are masked by the same bool mask (size = old rows).
  void keepRows(int g, const torch::Tensor& keep_mask, const torch::Tensor& new_param);
  /// new_param = cat(old_param[indices], extra rows): moments are gathered at `indices` (int64 (K), rows of the
  /// old param) and get zero rows for the rest of new_param. No host synchronisation.
  void gatherRows(int g, const torch::Tensor& indices, const torch::Tensor& new_param);
  /// Resets the moments of rows `rows_mask` to zero and rebinds to `new_param` (same shape); used
  /// when values are overwritten wholesale (3DGS's opacity reset replaces the optimizer tensor).
  void resetRows(int g, const torch::Tensor& rows_mask, const torch::Tensor& new_param);
  /// Rebinds a group to a new tensor of the SAME shape without touching the moments.
  void rebind(int g, const torch::Tensor& new_param);

 private:
  Group& mutableGroup(int g);
  /// The fused CUDA step of every group with a grad; false (nothing done) when it does not apply.
  bool stepFusedCuda(const torch::Tensor& visible, bool masked);
  AdamOptions options_;
  std::vector<Group> groups_;
};

}  // namespace geogs::mapper
