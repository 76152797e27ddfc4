// Baselines for the picking statistics, so that the matched filter's worth is measured, not
// assumed. Both run on the same images, the same hand and the same seeds as the PJ detector.
//
//  - BlindProposer: random sites and random jaw angles inside the image (seeded). It looks at
//    the image only to tell an empty bin: no pixel of a 3×3-smoothed image reaches
//    `empty_gray` above the image's darkest level.
//  - BrightestSpotProposer: the brightest places of a box-smoothed image (the same ordered list,
//    S, T and D as the PJ detector, T in gray levels above the darkest smoothed value), with the
//    jaw angle from the local intensity gradient: the dominant gradient direction of the
//    structure tensor over the PJ window — across a bright bar, i.e. the closing direction.
//
// Integers in the smoothing and the peak list; the structure tensor's angle in floating point.
#pragma once

#include <cstdint>
#include <vector>

#include "holdsite/vision/detector_config.hpp"
#include "holdsite/vision/holdsite.hpp"
#include "holdsite/vision/peaks.hpp"
#include "holdsite/vision/proposer.hpp"

namespace holdsite {

class BlindProposer final : public Proposer {
 public:
  BlindProposer(const DetectorConfig& config, int width, int height, std::uint64_t seed, double empty_gray = 40.0);
  bool begin(Gray8View image, FailureMemory* memory) override;
  bool step() override;
  int count() const override { return count_; }
  const Holdsite& holdsite(int i) const override { return out_[static_cast<std::size_t>(i)]; }
  std::uint64_t ops() const override { return ops_; }
  const char* name() const override { return "blind"; }
  const char* error() const override { return error_; }

 private:
  std::uint64_t next();
  DetectorConfig config_;
  int width_, height_;
  std::uint64_t state_;
  int empty_gray_;
  std::vector<Holdsite> out_;
  Gray8View image_;
  FailureMemory* memory_ = nullptr;
  int row_ = 0, count_ = 0, lo_ = 255, hi_ = 0;
  bool done_ = true;
  std::uint64_t ops_ = 0;
  const char* error_ = "";
};

class BrightestSpotProposer final : public Proposer {
 public:
  BrightestSpotProposer(const DetectorConfig& config, int width, int height, int smooth = 5);
  bool begin(Gray8View image, FailureMemory* memory) override;
  bool step() override;
  int count() const override { return count_; }
  const Holdsite& holdsite(int i) const override { return out_[static_cast<std::size_t>(i)]; }
  std::uint64_t ops() const override { return ops_; }
  const char* name() const override { return "brightest"; }
  const char* error() const override { return error_; }

 private:
  double gradient_angle(int x, int y) const;
  DetectorConfig config_;
  int width_, height_, smooth_, margin_;
  Grid grid_;
  PeakList peaks_;
  std::vector<std::int32_t> box_;    // smoothed sums on the grid (smooth² × mean)
  std::vector<std::uint8_t> mask_;
  std::vector<Holdsite> out_;
  Gray8View image_;
  FailureMemory* memory_ = nullptr;
  int row_ = 0, count_ = 0, stage_ = 0;
  std::int32_t lo_ = 0;
  std::uint64_t ops_ = 0;
  const char* error_ = "";
};

}  // namespace holdsite
