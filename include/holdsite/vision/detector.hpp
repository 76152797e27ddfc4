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

// The jaws' two finger footprints, for the clearance ranking: sizes in input pixels. The
// fingers come down at a candidate's angle on either side of its centre; the proximity sensor
// stops the hand over the surface at the centre and the fingertips then go `insertion` below it.
// Anything in a footprint higher than that is what a finger lands on (an OVERLOAD).
// On a height image (16-bit, higher = closer) that is a height; on an intensity image it is read
// through the image model's fall-off with depth, I ∝ exp(−3 d / c_w): a surface `insertion` lower
// than the centre's is exp(−3·insertion/c_w) as bright as it, other things equal, so a footprint
// sample brighter than that fraction of the centre's brightness is taken for a part there.
struct FingerFootprint {
  double inner = 0.0;      // from the centre to a finger's inner face, along the closing direction
  double thickness = 0.0;  // a finger along the closing direction
  double width = 0.0;      // a finger across it
  double insertion = 0.0;  // mm: the fingertips' depth below the centre's surface
  double falloff = 0.0;    // mm: the image model's c_w (intensity input only; 0 on height images)
  bool enabled() const { return thickness > 0.0 && width > 0.0; }
};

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

  int count() const override { return count_; }
  const Holdsite& holdsite(int i) const override { return holdsites_[static_cast<std::size_t>(i)]; }
  const Holdsite* holdsites() const { return holdsites_.data(); }
  const char* error() const override { return error_; }
  const char* name() const override { return "pj"; }

  const DetectorConfig& config() const { return config_; }
  // The finger footprints checked at each candidate (rank = clearance; a default-constructed one,
  // all zero, turns the check off). A candidate whose footprint holds a sample higher (brighter)
  // than its centre's surface less the insertion (and [detector] footprint_margin) ranks after
  // every clear one (clearance − 2); Holdsite::finger_room says by how much. Configuration: throws ConfigError naming the bad size; allocates nothing,
  // so it may be set between frames (the two bins' cameras differ a little in scale).
  void set_footprint(const FingerFootprint& f);
  const FingerFootprint& footprint() const { return footprint_; }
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
  template <typename T>
  void fingers(ImageView<T> image, Holdsite& h, const Direction& d) const;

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
  // The finger footprints' sample positions (Q16 pixels, fixed capacity: set_footprint allocates
  // nothing): along the closing direction from the inner face outwards, and across it.
  static constexpr int kMaxFootprint = 16;
  FingerFootprint footprint_;
  std::array<std::int64_t, kMaxFootprint> foot_u_{}, foot_v_{};
  int foot_nu_ = 0, foot_nv_ = 0;
  std::int64_t foot_insertion_q32_ = 0;  // height images: counts, Q32
  std::int64_t foot_ratio_q16_ = 0;      // intensity: the fingertips' brightness over the centre's, Q16
  bool depth_ = false;  // 16-bit input
  std::vector<Holdsite> holdsites_;
  std::vector<Direction> dirs_;  // beside holdsites_
  int count_ = 0;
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
