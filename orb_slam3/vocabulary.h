// A visual vocabulary trained online from the map's own descriptors (no prebuilt DBoW2 file exists):
// binary k-majority clustering (k-means for Hamming space, Grana et al. 2013) of ORB descriptors into
// a flat set of words, TF-IDF weighting and DBoW2's L1 similarity s(a, b) = 1 - |a/|a| - b/|b||_1 / 2.
// An inverted index (word -> keyframes) serves loop-candidate and relocalisation queries.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <utility>
#include <vector>

namespace geogs::orb {

/// Sparse bag-of-words vector: (word id, weight), sorted by word id, L1-normalised.
using BowVector = std::vector<std::pair<int, float>>;

struct VocabularyOptions {
  int num_words = 1000;     ///< clusters; ~1 word per 10 training descriptors keeps words populated
  int iterations = 10;      ///< k-majority rounds (assignments stop changing after ~5-10)
  uint64_t seed = 12345;    ///< seeding of the k-means++ initialisation (deterministic)
  void Check() const;
};

class Vocabulary {
 public:
  /// Clusters the rows of `descriptors` (CV_8U, 32 columns); `image_of_row[i]` names the image
  /// (keyframe) each row came from, used for the IDF weights log(N / n_w).
  void train(const cv::Mat& descriptors, const std::vector<int>& image_of_row, const VocabularyOptions& options);
  bool trained() const { return !words_.empty(); }
  int numWords() const { return words_.rows; }
  int wordOf(const uchar* descriptor) const;
  /// TF-IDF bag of words of a descriptor set, L1-normalised.
  BowVector transform(const cv::Mat& descriptors) const;
  /// DBoW2 L1 score in [0, 1].
  static double score(const BowVector& a, const BowVector& b);

 private:
  cv::Mat words_;           ///< num_words x 32, CV_8U
  std::vector<float> idf_;  ///< per word
};

}  // namespace geogs::orb
