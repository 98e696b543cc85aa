// Minimal owning images (row-major, interleaved channels). No OpenCV: the mapper and the
// rasterizer must build on machines whose OpenCV lacks imgcodecs; the tracker wraps these in
// cv::Mat headers without copying (cv::Mat(h, w, CV_8UC3, img.data())).
#pragma once

#include <cstdint>
#include <vector>

namespace geogs {

template <typename T>
class Image {
 public:
  Image() = default;
  Image(int width, int height, int channels, T fill = T{})
      : width_(width), height_(height), channels_(channels),
        data_(static_cast<size_t>(width) * height * channels, fill) {}

  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return channels_; }
  bool empty() const { return data_.empty(); }
  size_t size() const { return data_.size(); }

  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  T& at(int x, int y, int c = 0) { return data_[(static_cast<size_t>(y) * width_ + x) * channels_ + c]; }
  const T& at(int x, int y, int c = 0) const {
    return data_[(static_cast<size_t>(y) * width_ + x) * channels_ + c];
  }
  std::vector<T>& vector() { return data_; }
  const std::vector<T>& vector() const { return data_; }

 private:
  int width_ = 0, height_ = 0, channels_ = 0;
  std::vector<T> data_;
};

using ImageRGB8 = Image<uint8_t>;  ///< 3 channels, R G B order
using ImageF = Image<float>;       ///< e.g. depth in metres (1 channel), 0 = invalid

}  // namespace geogs
