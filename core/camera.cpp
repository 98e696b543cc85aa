#include "core/camera.h"

#include <cmath>

#include "core/error.h"

namespace geogs {

PinholeIntrinsics PinholeIntrinsics::scaled(double factor) const {
  PinholeIntrinsics k = *this;
  k.width = static_cast<int>(std::lround(width * factor));
  k.height = static_cast<int>(std::lround(height * factor));
  k.fx = fx * factor;
  k.fy = fy * factor;
  k.cx = (cx + 0.5) * factor - 0.5;
  k.cy = (cy + 0.5) * factor - 0.5;
  return k;
}

void PinholeIntrinsics::check(const std::string& where) const {
  if (width <= 0) throwInputError(where, "width", width, "must be > 0");
  if (height <= 0) throwInputError(where, "height", height, "must be > 0");
  if (!(std::isfinite(fx) && fx > 0)) throwInputError(where, "fx", fx, "must be finite and > 0");
  if (!(std::isfinite(fy) && fy > 0)) throwInputError(where, "fy", fy, "must be finite and > 0");
  if (!std::isfinite(cx)) throwInputError(where, "cx", cx, "must be finite");
  if (!std::isfinite(cy)) throwInputError(where, "cy", cy, "must be finite");
  for (size_t i = 0; i < dist.size(); ++i)
    if (!std::isfinite(dist[i]))
      throwInputError(where, "dist[" + std::to_string(i) + "]", dist[i], "must be finite");
}

}  // namespace geogs
