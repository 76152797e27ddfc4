// The whole holdsite detector: PJ filter at 0° and 90° → magnitude → ordered peak list (with the
// failure memory's inhibitions) → 45°/135° filters and the angle at the selected peaks only →
// (rank = clearance) the jaws' bands measured at that angle and the list re-ranked by them.
//
// Why the re-ranking: M sums both minus bands, so a site with one jaw over the bin floor and the
// other on a neighbouring part still scores high, and the 0°/90° magnitude is not the response
// at the part's angle. The fingers need *each* jaw region free, down below the surface the
// proximity sensor stops on; in the image model a region is darker the deeper it lies, so the
// brighter jaw band over the plus band, max(M1, M2)/P, is an amplitude-free measure of how
// crowded the worse jaw is (0: both jaws over black, 1: a jaw as high as the part).
// rank = magnitude keeps the paper's list exactly (ranked by M, S peaks).
//
// Embedded style: the constructor validates the configuration and allocates every buffer for one
// image size; begin()/step()/detect() then allocate nothing, throw nothing and run bounded
// loops. The filter and peak stages use integers only; floating point appears only in the angle
// stage and in converting results to gray levels for the caller.
//
// Resumable: begin() starts a frame and each step() does one bounded slice (one output row of
// the filter and its peak scan; one peak's 45°/135° responses, angle and jaw bands; or one
// holdsite's refined centre), so a cooperative executive can interleave vision with the arm
// task. detect() runs all slices.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "holdsite/vision/detector_config.hpp"
#include "holdsite/vision/failure_memory.hpp"
#include "holdsite/vision/holdsite.hpp"
#include "holdsite/vision/orientation.hpp"
#include "holdsite/vision/peaks.hpp"
#include "holdsite/vision/pj_filter.hpp"
#include "holdsite/vision/proposer.hpp"

namespace holdsite {

class Detector final : public Proposer {
 public:
  Detector(const DetectorConfig& config, int image_width, int image_height, std::uint32_t max_value = 255);

  // Incremental use. `memory` may be null; when given, its active sites are masked and after
  // the frame one image is counted down (FailureMemory::advance). Returns false on a size
  // mismatch or a null image (no work is done; error() says why).
  bool begin(Gray8View image, FailureMemory* memory = nullptr) override;
  bool begin(Gray16View image, FailureMemory* memory = nullptr);
  bool step() override;  // one slice; false when the frame is finished
  bool done() const { return stage_ == Stage::Done; }

  // Whole frame: returns the number of holdsites (0: empty bin), or -1 on a size mismatch.
  template <typename T>
  int detect(ImageView<T> image, FailureMemory* memory = nullptr) {
    if (!begin(image, memory)) return -1;
    while (step()) {
    }
    return count();
  }

  // Cells of the grid (Grid::size() bytes, owned by the caller; nullptr: none) where a window's
  // bands may reach the bin's walls: set by the controller from its bin model (bin_model.hpp).
  // There the step from the floor to a darker wall alone gives M up to 2 × the step (one minus
  // band on the wall, the plus band on bare floor), so a peak there is a holdsite only if its
  // plus band stands above both jaw bands by T: a part is brighter than the floor on both sides.
  // Takes effect from the next begin().
  void set_wall_band(const std::uint8_t* cells) { wall_band_ = cells; }
  // Peaks of the last frame dropped in the wall band (their plus band did not stand above both jaws).
  int wall_band_dropped() const { return wall_dropped_; }
  // Pixels: the farthest a band sample lies from a window's centre, plus one (any angle).
  int band_reach() const { return band_reach_; }

  int count() const override { return count_; }
  const Holdsite& holdsite(int i) const override { return holdsites_[static_cast<std::size_t>(i)]; }
  const Holdsite* holdsites() const { return holdsites_.data(); }
  const char* error() const override { return error_; }
  const char* name() const override { return "pj"; }

  const DetectorConfig& config() const { return config_; }
  const PJFilter& filter() const { return filter_; }
  const Grid& grid() const { return filter_.grid(); }
  const std::uint8_t* inhibit_mask() const { return mask_.data(); }
  // Operations executed by the last (or current) frame, across all stages.
  std::uint64_t ops() const override { return filter_.ops() + extra_ops_; }
  int slices() const { return slices_; }
  std::int32_t threshold_numerator() const { return peaks_.threshold(); }

  // Angle responses and estimates at one input pixel, for experiments (not allocation-free
  // guarantees beyond the detector's own). The filter must have run on `image`.
  template <typename T>
  Holdsite measure(ImageView<T> image, int x, int y) const;

 private:
  // cell: the grid cell at (x, y) whose R0, R90 the filter holds, or −1 (summed directly).
  template <typename T>
  Holdsite estimate(ImageView<T> image, int x, int y, bool all, int cell) const;
  enum class Stage { Idle, Filter, Angles, Refine, Done };
  template <typename T>
  bool begin_impl(ImageView<T> image, FailureMemory* memory);
  template <typename T>
  void late_step(ImageView<T> image);  // one candidate's angle, or one holdsite's refinement
  template <typename T>
  void band_sums(ImageView<T> image, std::int64_t cx, std::int64_t cy, std::int64_t cq, std::int64_t sq, double out[3]) const;
  // A holdsite's closing direction: cos and sin, and the same in Q16 for the band sums. Made once
  // per candidate (the bands) and kept for its refinement.
  struct Direction {
    double c = 1.0, s = 0.0;
    std::int64_t cq = 65536, sq = 0;
  };
  static Direction direction(double angle_deg);
  template <typename T>
  void bands(ImageView<T> image, Holdsite& h, const Direction& d) const;
  template <typename T>
  void refine(ImageView<T> image, Holdsite& h, const Direction& d) const;

  DetectorConfig config_;
  PJFilter filter_;
  PeakList peaks_;
  RotatedPJ rot45_, rot135_;
  HarmonicPJ harmonic_;
  std::vector<std::uint8_t> mask_;
  std::vector<std::int64_t> band_v_, band_p_, band_m_;  // bands' sample positions, Q16 pixels
  int band_reach_ = 0;  // pixels: farthest read of a band sample from the centre, plus one
  // The same samples for the vector path: per lane u (pixels, signed) and the lane's weight in
  // the plus, u < 0 and u > 0 band (1 or 0), lanes padded to a multiple of 8; v in pixels.
  std::vector<float> lanes_u_, lanes_wp_, lanes_wn_, lanes_wq_, lanes_v_;
  std::vector<Holdsite> holdsites_;
  std::vector<Direction> dirs_;  // beside holdsites_
  int count_ = 0;
  int kept_ = 0;  // Angles: candidates kept so far (holdsites_[0, kept_))
  const std::uint8_t* wall_band_ = nullptr;
  const std::uint8_t* band_ = nullptr;  // wall_band_ as of begin()
  int wall_dropped_ = 0;
  bool masked_ = false;
  FailureMemory* memory_ = nullptr;
  Gray8View img8_;
  Gray16View img16_;
  double unit_ = 1.0;  // physical units (gray levels, or mm for 16-bit depth) per input count
  Stage stage_ = Stage::Idle;
  std::uint64_t extra_ops_ = 0;
  int slices_ = 0;
  int next_ = 0;  // Filter: the next row to scan; Angles: the next peak to measure; Refine: the next holdsite
  const char* error_ = "";
};

}  // namespace holdsite
