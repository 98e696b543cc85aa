#include "system/image_metrics.h"

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "core/error.h"

namespace geogs::system {
namespace {

void checkSameSize(const ImageF& a, const ImageF& b, const char* what) {
  if (a.empty() || b.empty()) throwInputError(what, "image", "empty", "must be non-empty");
  if (a.width() != b.width() || a.height() != b.height() || a.channels() != b.channels())
    throwInputError(what, "size",
                    std::to_string(a.width()) + "x" + std::to_string(a.height()) + "x" + std::to_string(a.channels()) +
                        " vs " + std::to_string(b.width()) + "x" + std::to_string(b.height()) + "x" +
                        std::to_string(b.channels()),
                    "must be equal");
}

std::vector<double> gaussianWindow(int n, double sigma) {
  std::vector<double> g(n);
  double sum = 0;
  for (int i = 0; i < n; ++i) {
    const double x = i - (n - 1) / 2.0;
    g[i] = std::exp(-x * x / (2 * sigma * sigma));
    sum += g[i];
  }
  for (double& v : g) v /= sum;
  return g;
}

// "Same" separable convolution with zero padding of a single-channel w x h plane.
std::vector<double> blur(const std::vector<double>& in, int w, int h, const std::vector<double>& g) {
  const int r = static_cast<int>(g.size()) / 2;
  std::vector<double> tmp(in.size(), 0.0), out(in.size(), 0.0);
  // Rows (then columns) are independent, so the threads write disjoint outputs and the result is
  // bitwise identical for any thread count (evaluate_rendering spends most of its time here).
#pragma omp parallel for schedule(static)
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double s = 0;
      for (int k = -r; k <= r; ++k) {
        const int xx = x + k;
        if (xx >= 0 && xx < w) s += g[k + r] * in[static_cast<size_t>(y) * w + xx];
      }
      tmp[static_cast<size_t>(y) * w + x] = s;
    }
#pragma omp parallel for schedule(static)
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double s = 0;
      for (int k = -r; k <= r; ++k) {
        const int yy = y + k;
        if (yy >= 0 && yy < h) s += g[k + r] * tmp[static_cast<size_t>(yy) * w + x];
      }
      out[static_cast<size_t>(y) * w + x] = s;
    }
  return out;
}

}  // namespace

ImageF toFloat01(const ImageRGB8& rgb) {
  ImageF out(rgb.width(), rgb.height(), rgb.channels());
  for (size_t i = 0; i < rgb.size(); ++i) out.data()[i] = rgb.data()[i] / 255.0f;
  return out;
}

namespace {
void checkDownsample(const ImageF& img, int factor, const char* what) {
  if (factor < 1) throwInputError(what, "factor", factor, "must be >= 1");
  if (img.width() / factor < 1 || img.height() / factor < 1)
    throwInputError(what, "image size", std::to_string(img.width()) + "x" + std::to_string(img.height()),
                    "holds no " + std::to_string(factor) + "x" + std::to_string(factor) + " block");
}
}  // namespace

ImageF boxDownsample(const ImageF& img, int factor) {
  checkDownsample(img, factor, "boxDownsample");
  const int w = img.width() / factor, h = img.height() / factor, C = img.channels();
  ImageF out(w, h, C);
  const double inv = 1.0 / (static_cast<double>(factor) * factor);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < C; ++c) {
        double sum = 0;
        for (int dy = 0; dy < factor; ++dy)
          for (int dx = 0; dx < factor; ++dx) sum += static_cast<double>(img.at(x * factor + dx, y * factor + dy, c));
        out.at(x, y, c) = static_cast<float>(sum * inv);
      }
  return out;
}

ImageF boxDownsampleDepth(const ImageF& depth, int factor) {
  checkDownsample(depth, factor, "boxDownsampleDepth");
  if (depth.channels() != 1) throwInputError("boxDownsampleDepth", "channels", depth.channels(), "must be 1");
  const int w = depth.width() / factor, h = depth.height() / factor;
  ImageF out(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double sum = 0;
      int n = 0;
      for (int dy = 0; dy < factor; ++dy)
        for (int dx = 0; dx < factor; ++dx) {
          const float d = depth.at(x * factor + dx, y * factor + dy);
          if (std::isfinite(d) && d > 0) sum += static_cast<double>(d), ++n;
        }
      out.at(x, y) = n > 0 ? static_cast<float>(sum / n) : 0.0f;
    }
  return out;
}

ImageRGB8 toRgb8(const ImageF& img) {
  ImageRGB8 out(img.width(), img.height(), img.channels());
  for (size_t i = 0; i < img.size(); ++i) {
    const float v = img.data()[i];
    const float c = std::isfinite(v) ? std::min(1.0f, std::max(0.0f, v)) : 0.0f;
    out.data()[i] = static_cast<uint8_t>(std::lround(c * 255.0f));
  }
  return out;
}

double meanSquaredError(const ImageF& a, const ImageF& b) {
  checkSameSize(a, b, "meanSquaredError");
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double d = static_cast<double>(a.data()[i]) - static_cast<double>(b.data()[i]);
    s += d * d;
  }
  return s / static_cast<double>(a.size());
}

double psnrOfMse(double mse) {
  if (mse <= 0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(1.0 / mse);
}

double psnr(const ImageF& a, const ImageF& b) { return psnrOfMse(meanSquaredError(a, b)); }

AffineColourFit fitAffineColour(const ImageF& a, const ImageF& b) {
  checkSameSize(a, b, "fitAffineColour");
  const int nc = a.channels();
  if (nc < 1 || nc > 3) throwInputError("fitAffineColour", "channels", nc, "must be 1, 2 or 3");
  AffineColourFit fit;
  const size_t plane = static_cast<size_t>(a.width()) * a.height();
  double sse = 0;
  for (int c = 0; c < nc; ++c) {
    // Normal equations of min sum (g x + o - y)^2 in centred form: g = cov(x, y) / var(x), o = my - g mx.
    double sx = 0, sy = 0;
    for (size_t i = 0; i < plane; ++i) {
      sx += static_cast<double>(a.data()[i * nc + c]);
      sy += static_cast<double>(b.data()[i * nc + c]);
    }
    const double mx = sx / static_cast<double>(plane), my = sy / static_cast<double>(plane);
    double sxx = 0, sxy = 0;
    for (size_t i = 0; i < plane; ++i) {
      const double x = static_cast<double>(a.data()[i * nc + c]) - mx, y = static_cast<double>(b.data()[i * nc + c]) - my;
      sxx += x * x;
      sxy += x * y;
    }
    const double g = sxx > 0 ? sxy / sxx : 1.0;
    fit.gain[c] = g;
    fit.bias[c] = my - g * mx;
    for (size_t i = 0; i < plane; ++i) {
      const double d = g * static_cast<double>(a.data()[i * nc + c]) + fit.bias[c] - static_cast<double>(b.data()[i * nc + c]);
      sse += d * d;
    }
  }
  fit.mse = sse / static_cast<double>(a.size());
  return fit;
}

void DepthSplitError::add(const ImageF& a, const ImageF& b, const ImageF& depth) {
  checkSameSize(a, b, "DepthSplitError");
  if (depth.channels() != 1 || depth.width() != a.width() || depth.height() != a.height())
    throwInputError("DepthSplitError", "depth size", std::to_string(depth.channels()) + "x" + std::to_string(depth.width()) + "x" +
                                                         std::to_string(depth.height()),
                    "must be 1 x the images' width x height");
  const size_t plane = static_cast<size_t>(a.width()) * a.height();
  for (size_t i = 0; i < plane; ++i) {
    const float d = depth.data()[i];
    const bool valid = std::isfinite(d) && d > 0;
    double e = 0;
    for (int c = 0; c < a.channels(); ++c) {
      const size_t k = i * static_cast<size_t>(a.channels()) + static_cast<size_t>(c);  // interleaved
      const double diff = static_cast<double>(a.data()[k]) - static_cast<double>(b.data()[k]);
      e += diff * diff;
    }
    (valid ? sse_valid : sse_invalid) += e;
    (valid ? values_valid : values_invalid) += static_cast<size_t>(a.channels());
  }
}

namespace {
double psnrOfPooled(double sse, size_t n) {
  if (n == 0) return std::numeric_limits<double>::quiet_NaN();
  if (sse <= 0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(static_cast<double>(n) / sse);
}
}  // namespace

double DepthSplitError::psnrValid() const { return psnrOfPooled(sse_valid, values_valid); }
double DepthSplitError::psnrInvalid() const { return psnrOfPooled(sse_invalid, values_invalid); }
double DepthSplitError::invalidFraction() const {
  const size_t n = values_valid + values_invalid;
  return n == 0 ? 0.0 : static_cast<double>(values_invalid) / static_cast<double>(n);
}

void SsimOptions::Check() const {
  const char* s = "SsimOptions";
  GEOGS_CHECK_OPTION(s, *this, window, window >= 1 && window % 2 == 1, "odd and >= 1");
  GEOGS_CHECK_OPTION(s, *this, sigma, std::isfinite(sigma) && sigma > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, k1, std::isfinite(k1) && k1 > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, k2, std::isfinite(k2) && k2 > 0, "finite and > 0");
}

namespace {

// Per-pixel SSIM averaged over channels, in double precision.
std::vector<double> ssimMapDouble(const ImageF& a, const ImageF& b, const SsimOptions& o) {
  o.Check();
  checkSameSize(a, b, "ssim");
  const int w = a.width(), h = a.height(), C = a.channels();
  const auto g = gaussianWindow(o.window, o.sigma);
  const double c1 = o.k1 * o.k1, c2 = o.k2 * o.k2;
  const size_t n = static_cast<size_t>(w) * h;
  std::vector<double> map(n, 0.0);
  std::vector<double> x(n), y(n), xx(n), yy(n), xy(n);
  for (int c = 0; c < C; ++c) {
    for (size_t i = 0; i < n; ++i) {
      x[i] = static_cast<double>(a.data()[i * C + c]);
      y[i] = static_cast<double>(b.data()[i * C + c]);
      xx[i] = x[i] * x[i];
      yy[i] = y[i] * y[i];
      xy[i] = x[i] * y[i];
    }
    const auto mx = blur(x, w, h, g), my = blur(y, w, h, g);
    const auto sxx = blur(xx, w, h, g), syy = blur(yy, w, h, g), sxy = blur(xy, w, h, g);
    for (size_t i = 0; i < n; ++i) {
      // Wang et al. 2004 Eq. 13 with local statistics from the Gaussian window.
      const double vx = sxx[i] - mx[i] * mx[i], vy = syy[i] - my[i] * my[i], cxy = sxy[i] - mx[i] * my[i];
      const double s = ((2 * mx[i] * my[i] + c1) * (2 * cxy + c2)) /
                       ((mx[i] * mx[i] + my[i] * my[i] + c1) * (vx + vy + c2));
      map[i] += s / C;
    }
  }
  return map;
}

}  // namespace

ImageF ssimMap(const ImageF& a, const ImageF& b, const SsimOptions& o) {
  const std::vector<double> m = ssimMapDouble(a, b, o);
  ImageF out(a.width(), a.height(), 1);
  for (size_t i = 0; i < m.size(); ++i) out.data()[i] = static_cast<float>(m[i]);
  return out;
}

double ssim(const ImageF& a, const ImageF& b, const SsimOptions& o) {
  const std::vector<double> m = ssimMapDouble(a, b, o);
  double s = 0;
  for (double v : m) s += v;
  return s / static_cast<double>(m.size());
}

ImageF absResidual(const ImageF& a, const ImageF& b) {
  checkSameSize(a, b, "absResidual");
  const int C = a.channels();
  ImageF out(a.width(), a.height(), 1, 0.0f);
  for (size_t i = 0; i < out.size(); ++i) {
    double s = 0;
    for (int c = 0; c < C; ++c) s += std::fabs(static_cast<double>(a.data()[i * C + c]) - static_cast<double>(b.data()[i * C + c]));
    out.data()[i] = static_cast<float>(s / C);
  }
  return out;
}

}  // namespace geogs::system
