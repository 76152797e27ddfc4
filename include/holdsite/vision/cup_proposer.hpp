// The vacuum cup's proposer ([detector] method = "cup"): the cup filter (cup_filter.hpp) → the
// paper's ordered peak list on its score (S, D, the failure memory's mask) → each peak's flat
// region and where the cup is aimed in it. python/holdsite/cup_filter.py (cup_propose) is its
// NumPy twin.
//
// Why the region: the filter accepts every lip-sized flat patch, so along a lying cylinder's crest
// the best-scoring patch may lie anywhere between the two ends, but the cup holds a cylinder only
// within a few millimetres of its middle (docs/sim.md, "The vacuum cup": the peel; in a pile and a
// carry, measured, about 6 mm). A peak's region is the set of grid cells whose score reaches T,
// joined where two cells' lip squares overlap (grid steps of at most R = (lip − 1) / stride either
// way): overlapping flat patches are one surface. Peaks of a region already taken are dropped.
//
// Where the cup is aimed (top_line_aim): from the region's centroid (or its cell nearest it) the
// top line is the direction of least brightness change over the lip's square (the structure
// tensor's, of 32 directions), walked both ways, a block of b × b pixels a pixel, to its edges: a
// block below 7/10 of the block two pixels back (or a rise above 10/7: something on top). An edge
// is clean (the part's end) unless the line comes back brighter than the top within lip + 3
// pixels (the top runs under a higher part). The cup goes to the middle between the edges when
// the top is seen whole (as long as cup_part_length, within 4 px) or both edges are clean; half
// the part's length from the one clean end when the other runs under a part or out of the image;
// nowhere when neither end is clean. A top shorter than the part with both ends clean is an end
// face (a standing cylinder's, or the raised end of a steep one: the pile's top layer renders
// level, so its brightness slope does not show the tilt); its worst block must reach cup_face_T,
// the face's shading turned as far as the bellows follow. There the lip centred on the aim's pixel must score T (its
// square flat and whole at the middle: nothing across the top, no hole) and the lip's opposite
// column, row and corner sums must not differ by more than a surface tilted beyond the bellows
// gives (cup_max_slope: the image model's exp(−3 d / c_w), integer ratios of 1024). A site within
// D of one already proposed (another region of the same top), or whose aim the failure memory
// inhibits, is dropped: each flat top is proposed once. The list holds max(S, candidates) peaks;
// the first S sites are proposed. sees_parts() says whether any cell reached T, inhibited or not:
// the bin's empty verdict (a bin whose tops are all remembered failures is not empty).
//
// All integer but the aim's final position (a binary fraction, exact in both the C++ and the twin).
//
// Same contract as the Detector: the constructor allocates; begin()/step() allocate nothing and
// never throw. step() is one output row of the filter and its peak scan, or one peak's region
// (at most the grid's cells, each with its (2R + 1)² neighbours) and its aim (the lip's square,
// two walks of at most cup_part_length + 2·lip + 3 blocks, the checks); the operations are counted.
#pragma once

#include <cstdint>
#include <vector>

#include "holdsite/vision/cup_filter.hpp"
#include "holdsite/vision/detector_config.hpp"
#include "holdsite/vision/holdsite.hpp"
#include "holdsite/vision/peaks.hpp"
#include "holdsite/vision/proposer.hpp"

namespace holdsite {

class CupProposer final : public Proposer {
 public:
  // S, candidates, D and stride from `config`, the filter and its threshold from config.cup.
  CupProposer(const DetectorConfig& config, int width, int height);
  bool begin(Gray8View image, FailureMemory* memory) override;
  bool step() override;
  int count() const override { return count_; }
  const Holdsite& holdsite(int i) const override { return out_[static_cast<std::size_t>(i)]; }
  std::uint64_t ops() const override { return filter_.ops() + extra_ops_; }
  const char* name() const override { return "cup"; }
  const char* error() const override { return error_; }
  // Whether any patch of the frame, inhibited or not, reached T: what the bin's empty verdict asks
  // (a bin whose flat tops are all remembered failures, tilted or hidden still shows parts).
  bool sees_parts() const override { return sees_parts_; }

  const CupFilter& filter() const { return filter_; }
  const Grid& grid() const { return filter_.grid(); }

 private:
  void region(int peak);  // one peak's flat region and aim
  // The top line through (X, Y) (1/1024 px) and where on it the cup goes, in 1/2^20 px; false when
  // its middle is not known or hidden.
  // `face`: the top was seen shorter than the part with both ends clean (an end face).
  bool top_line_aim(std::int64_t X, std::int64_t Y, std::int64_t& ax, std::int64_t& ay, bool& face);
  // Along (c, s) from (X, Y): the top's edge in half pixels (-1: none before the border or tmax),
  // whether it is clean (the part's end), and the blocks read.
  int walk(std::int64_t X, std::int64_t Y, int c, int s, bool& clean, int& blocks) const;
  bool tilted(int left, int top) const;

  DetectorConfig config_;
  CupFilter filter_;
  PeakList peaks_;
  std::int32_t threshold_;
  std::int32_t face_threshold_;       // cup_face_T in the score's units
  int reach_;                         // R: grid steps within which two cells' lip squares overlap
  std::vector<std::int32_t> row_;     // one grid row of the score for the peak list (rejected: 0)
  std::vector<std::uint8_t> mask_;    // the failure memory's, on the grid
  std::vector<std::int16_t> owner_;   // per cell: 1 + the peak whose region holds it, or 0
  std::vector<std::int32_t> cells_;   // the region being measured (a stack, then its cells)
  std::vector<Holdsite> out_;
  std::int64_t tilt_axis_, tilt_diag_;  // the tilt test's ratios, of 1024
  std::int64_t length_;            // the part's length, 1/1024 px
  int dirs_[32][2];                     // unit vectors of 1024, 180°/32 apart
  bool sees_parts_ = false;
  FailureMemory* memory_ = nullptr;
  bool masked_ = false;
  enum class Stage { Idle, Filter, Regions, Done } stage_ = Stage::Idle;
  int next_ = 0, count_ = 0;
  std::uint64_t extra_ops_ = 0;
  const char* error_ = "";
};

}  // namespace holdsite
