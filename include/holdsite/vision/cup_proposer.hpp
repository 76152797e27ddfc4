// The vacuum cup's proposer ([detector] method = "cup"): the cup filter (cup_filter.hpp) → the
// paper's ordered peak list on its score (S, D, the failure memory's mask) → each peak's flat
// region and where the cup is aimed in it. python/holdsite/cup_filter.py (cup_propose) is its
// NumPy twin.
//
// Why the region: the filter accepts every lip-sized flat patch, so along a lying cylinder's crest
// the best-scoring patch may lie anywhere between the two ends, but the cup holds a cylinder only
// within about 1.5 cm of its middle (docs/sim.md, "The vacuum cup": the peel). A peak's region is
// the set of grid cells whose score reaches T, joined where two cells' lip squares overlap (grid
// steps of at most R = (lip − 1) / stride either way): overlapping flat patches are one surface.
// On a crest that runs diagonally to the image axes the accepted cells are a sparse line (the
// square lip's corners leave the crest first), which 4- or 8-neighbours would cut into single
// cells; two parts' tops stay apart, since a patch is accepted only with the parts' edges outside
// its square (two cylinders end to end: their accepted cells at least a lip apart). The cup is
// aimed at the region's centroid (or the region's cell nearest it, for a region bent round a
// corner or a sparse line): the middle of a lying cylinder's crest, the centre of an upright one's
// face. Peaks of a region already taken, and regions whose aim the failure memory inhibits, are
// dropped: each flat top is proposed once. The list holds max(S, candidates) peaks (a long crest
// holds several D apart); the first S regions are proposed.
//
// Same contract as the Detector: the constructor allocates; begin()/step() allocate nothing and
// never throw. step() is one output row of the filter and its peak scan, or one peak's region
// (at most the grid's cells, each with its (2R + 1)² neighbours); the operations are counted.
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
  bool top_line_aim(std::int64_t X, std::int64_t Y, std::int64_t& ax, std::int64_t& ay);
  // Along (c, s) from (X, Y): the top's edge in half pixels (-1: none before the border or tmax),
  // whether it is clean (the part's end), and the blocks read.
  int walk(std::int64_t X, std::int64_t Y, int c, int s, bool& clean, int& blocks) const;
  bool tilted(int left, int top) const;

  DetectorConfig config_;
  CupFilter filter_;
  PeakList peaks_;
  std::int32_t threshold_;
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
