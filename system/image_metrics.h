// Full-reference image metrics for the rendering evaluation, on the CPU in double precision and
// independent of libtorch (so they also serve as an oracle for the mapper's torch losses).
#pragma once

#include <cstddef>  // size_t for core/image.h

#include "core/image.h"

namespace geogs::system {

/// RGB8 -> float image with values in [0, 1] (same layout, 3 channels).
ImageF toFloat01(const ImageRGB8& rgb);
/// Float [0,1] -> RGB8 with rounding and clamping.
ImageRGB8 toRgb8(const ImageF& img);

/// `img` box-filtered over factor x factor blocks, each output value the mean of its block per channel; sizes
/// floored, so trailing rows / columns that fill no block are dropped. This is how the mapper makes its training
/// targets at training.resolution_scale = 1 / factor (keyframe_store.cpp's average pooling of the [0, 1] colour),
/// so a map trained at reduced size can be scored against what it was trained on. factor 1 returns a copy;
/// throws InputError when factor < 1 or the image has no full block.
ImageF boxDownsample(const ImageF& img, int factor);
/// Depth (1 channel, metres) over factor x factor blocks: the mean of each block's valid (> 0, finite) values,
/// 0 where none is valid: the mapper's training depth at the same scale.
ImageF boxDownsampleDepth(const ImageF& depth, int factor);

/// Mean squared error over all pixels and channels. Throws InputError if sizes differ or empty.
double meanSquaredError(const ImageF& a, const ImageF& b);

/// PSNR in dB of a mean squared error of signals in [0, 1]: 10 log10(1 / mse); +infinity for mse <= 0.
double psnrOfMse(double mse);
/// PSNR in dB for signals in [0, 1]: psnrOfMse(meanSquaredError(a, b)). Identical images give +infinity.
double psnr(const ImageF& a, const ImageF& b);

/// Per-channel gain and bias fitted by least squares so that gain * a + bias is closest to b: how much of a
/// rendering's error is one global photometric change (a camera's auto exposure / white balance between the
/// frames a map was trained on and this one) rather than structure. Diagnostic only: the protocol scores the
/// render as it is. A constant channel of `a` gets gain 1 and the bias of the means.
struct AffineColourFit {
  double gain[3] = {1, 1, 1};
  double bias[3] = {0, 0, 0};
  double mse = 0;  ///< mean squared error of gain * a + bias against b over all pixels and channels
};
/// `a`, `b` the same size with 1-3 interleaved channels; throws InputError otherwise.
AffineColourFit fitAffineColour(const ImageF& a, const ImageF& b);

/// Squared error split by whether the frame's depth is valid there (> 0 and finite): how a map renders
/// where the sensor gave no depth (holes, no seeds) against where it did. Accumulates over frames.
struct DepthSplitError {
  double sse_valid = 0, sse_invalid = 0;  ///< summed squared error over channels
  size_t values_valid = 0, values_invalid = 0;  ///< pixel-channel values in each sum
  /// Adds one frame: `a`, `b` images in [0, 1] (interleaved channels), `depth` 1 channel of the same size in
  /// metres. Throws InputError on sizes.
  void add(const ImageF& a, const ImageF& b, const ImageF& depth);
  /// PSNR of the pooled MSE of each kind (10 log10(1 / MSE)); NaN when no value of that kind was added.
  double psnrValid() const;
  double psnrInvalid() const;
  /// Fraction of the pixels added so far without valid depth.
  double invalidFraction() const;
};

struct SsimOptions {
  int window = 11;       ///< Gaussian window side (Wang et al. 2004; 3DGS / Photo-SLAM use 11)
  double sigma = 1.5;    ///< Gaussian std-dev in pixels (same sources)
  double k1 = 0.01;      ///< C1 = (k1 L)^2 with dynamic range L = 1 (Wang et al. 2004)
  double k2 = 0.03;      ///< C2 = (k2 L)^2
  void Check() const;
};

/// SSIM averaged over pixels and channels. Local statistics use the separable normalised Gaussian
/// window with zero padding outside the image ("same" convolution), exactly as 3DGS's ssim()
/// (and therefore Photo-SLAM's training loss and its evaluation) computes it, so numbers compare.
double ssim(const ImageF& a, const ImageF& b, const SsimOptions& options = {});

/// Per-pixel SSIM map (1 channel, mean over colour channels), same convention.
ImageF ssimMap(const ImageF& a, const ImageF& b, const SsimOptions& options = {});

/// Per-pixel mean absolute residual over channels, |a - b|_1 / C (1 channel), the quantity the
/// residual heat maps show (the paper's ED residual, normalised by the channel count).
ImageF absResidual(const ImageF& a, const ImageF& b);

}  // namespace geogs::system
