#include "orb_slam3/vocabulary.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>

#include "core/error.h"
#include "orb_slam3/map.h"

namespace geogs::orb {

void VocabularyOptions::Check() const {
  GEOGS_CHECK_OPTION("VocabularyOptions", *this, num_words, num_words >= 2 && num_words <= 100000, "in [2, 100000]");
  GEOGS_CHECK_OPTION("VocabularyOptions", *this, iterations, iterations >= 1 && iterations <= 100, "in [1, 100]");
}

int Vocabulary::wordOf(const uchar* d) const {
  int best = 0, best_dist = std::numeric_limits<int>::max();
  for (int w = 0; w < words_.rows; ++w) {
    const int dist = descriptorDistance(d, words_.ptr(w));
    if (dist < best_dist) {
      best_dist = dist;
      best = w;
    }
  }
  return best;
}

void Vocabulary::train(const cv::Mat& desc, const std::vector<int>& image_of_row, const VocabularyOptions& options) {
  options.Check();
  if (desc.empty() || desc.cols != 32 || desc.type() != CV_8U)
    throwInputError("Vocabulary::train", "descriptors", desc.cols, "must be a non-empty N x 32 CV_8U matrix");
  if (image_of_row.size() != static_cast<size_t>(desc.rows))
    throwInputError("Vocabulary::train", "image_of_row.size()", image_of_row.size(), "must equal descriptors.rows");
  const int n = desc.rows;
  const int k = std::min(options.num_words, n);
  std::mt19937_64 rng(options.seed);
  // k-means++ seeding: each new centre is drawn with probability proportional to d^2 to the nearest centre.
  std::vector<int> min_d(n, std::numeric_limits<int>::max());
  cv::Mat centers(k, 32, CV_8U);
  int first = static_cast<int>(rng() % static_cast<uint64_t>(n));
  desc.row(first).copyTo(centers.row(0));
  for (int c = 1; c < k; ++c) {
    double total = 0;
    for (int i = 0; i < n; ++i) {
      min_d[i] = std::min(min_d[i], descriptorDistance(desc.ptr(i), centers.ptr(c - 1)));
      total += static_cast<double>(min_d[i]) * min_d[i];
    }
    double r = std::uniform_real_distribution<double>(0, total)(rng);
    int pick = n - 1;
    for (int i = 0; i < n; ++i) {
      r -= static_cast<double>(min_d[i]) * min_d[i];
      if (r <= 0) {
        pick = i;
        break;
      }
    }
    desc.row(pick).copyTo(centers.row(c));
  }
  words_ = centers;
  std::vector<int> assign(n, -1);
  for (int it = 0; it < options.iterations; ++it) {
    bool changed = false;
    for (int i = 0; i < n; ++i) {
      const int w = wordOf(desc.ptr(i));
      if (w != assign[i]) {
        assign[i] = w;
        changed = true;
      }
    }
    if (!changed) break;
    // Majority vote per bit: the Hamming-space centroid.
    std::vector<std::array<int, 256>> ones(k);
    std::vector<int> count(k, 0);
    for (auto& o : ones) o.fill(0);
    for (int i = 0; i < n; ++i) {
      const uchar* d = desc.ptr(i);
      auto& o = ones[assign[i]];
      ++count[assign[i]];
      for (int b = 0; b < 256; ++b) o[b] += (d[b >> 3] >> (b & 7)) & 1;
    }
    for (int w = 0; w < k; ++w) {
      if (count[w] == 0) continue;  // keep the old centre
      uchar* c = words_.ptr(w);
      for (int byte = 0; byte < 32; ++byte) {
        uchar v = 0;
        for (int bit = 0; bit < 8; ++bit)
          if (2 * ones[w][byte * 8 + bit] > count[w]) v |= static_cast<uchar>(1u << bit);
        c[byte] = v;
      }
    }
  }
  // IDF: log(N_images / images containing the word); unseen words get the maximum weight.
  std::set<int> images(image_of_row.begin(), image_of_row.end());
  std::vector<std::set<int>> word_images(k);
  for (int i = 0; i < n; ++i) word_images[assign[i]].insert(image_of_row[i]);
  const double n_img = static_cast<double>(images.size());
  idf_.assign(k, 0.0f);
  for (int w = 0; w < k; ++w)
    idf_[w] = static_cast<float>(std::log(n_img / std::max<double>(1.0, static_cast<double>(word_images[w].size()))));
}

BowVector Vocabulary::transform(const cv::Mat& desc) const {
  std::map<int, float> acc;
  for (int i = 0; i < desc.rows; ++i) {
    const int w = wordOf(desc.ptr(i));
    acc[w] += idf_[w];
  }
  BowVector v(acc.begin(), acc.end());
  double sum = 0;
  for (auto& e : v) sum += static_cast<double>(std::fabs(e.second));
  if (sum > 0)
    for (auto& e : v) e.second = static_cast<float>(static_cast<double>(e.second) / sum);
  return v;
}

double Vocabulary::score(const BowVector& a, const BowVector& b) {
  // |a - b|_1 = 2 - sum over shared words of (|a_i| + |b_i| - |a_i - b_i|) for L1-normalised vectors.
  double s = 0;
  auto ia = a.begin(), ib = b.begin();
  while (ia != a.end() && ib != b.end()) {
    if (ia->first == ib->first) {
      s += static_cast<double>(std::fabs(ia->second) + std::fabs(ib->second) - std::fabs(ia->second - ib->second));
      ++ia;
      ++ib;
    } else if (ia->first < ib->first) {
      ++ia;
    } else {
      ++ib;
    }
  }
  return s / 2.0;
}

}  // namespace geogs::orb
