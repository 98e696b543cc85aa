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

/// Mean squared error over all pixels and channels. Throws InputError if sizes differ or empty.
double meanSquaredError(const ImageF& a, const ImageF& b);

/// PSNR in dB for signals in [0, 1]: 10 log10(1 / MSE). Identical images give +infinity.
double psnr(const ImageF& a, const ImageF& b);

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
