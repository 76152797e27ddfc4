// The vacuum cup's holdsite filter: a flat, unbroken patch the size of the lip (issue 17, part 2;
// python/holdsite/cup_filter.py is its NumPy twin and says why it is made so).
//
// At each grid centre the lip's L × L square (L = 3·b, b odd) is split into 3 × 3 blocks of b × b
// pixels: the lip's ring (eight sectors) and its centre. The patch is rejected when the blocks'
// sums differ by more than max_spread·b² (a hole, an edge or another part under one sector) or
// when n·ΣI² − (ΣI)² exceeds max_var·n² (n = L², a grey variance above max_var); an accepted patch
// scores its worst (lowest) block's sum, since in the cell's image model a nearer surface is
// brighter. Nonlinear (a minimum and two tests), from integer running sums of I and I² (64-bit
// integral images, made row by row as the output rows need them): its cost per output pixel does
// not depend on L, as the PJ filter's does not on its window.
#pragma once

#include <cstdint>
#include <vector>

#include "holdsite/image.hpp"
#include "holdsite/vision/pj_filter.hpp"  // Grid

namespace holdsite {

// The defaults are the design for the cylinder, the one part type whose top the 30 mm lip seals
// on, at 128² (`holdsite design-filter --hand vacuum --part cylinder`; tests/vision/test_cup_filter.py
// checks that they agree).
struct CupWindow {
  int lip = 9;          // L, the lip's square side in pixels: 3 × an odd block side
  int max_spread = 55;  // grey levels between the brightest and the darkest block's mean
  int max_var = 518;    // grey variance over the square

  int block() const { return lip / 3; }
  int margin() const { return lip / 2; }
  // Throws ConfigError naming the offending parameter.
  void validate() const;
};

// [detector] cup_*: the cup filter's window and the peak list's threshold on its score.
struct CupConfig {
  CupWindow window;
  // The worst block's mean grey level a site must reach (the design's T over the block's area):
  // brighter than a surface one section below the part's top.
  double T = 41.9;
  // Where the cup is aimed on a flat top (cup_proposer.hpp): the part's length along its top line,
  // pixels (the cylinder's 150 mm at 128²), and the steepest brightness slope, natural log a
  // pixel, of a surface the cup still seals on (the image model's exp(-3 d / c_w) on the bellows'
  // 20° at 128²); both from `holdsite design-filter --hand vacuum`.
  double part_length = 53.3;
  double max_slope = 0.0307;
  // The worst block's mean grey level an end face must reach (a top seen shorter than the part,
  // both its ends clean: a standing cylinder's face, or the raised end of a steep one): the pile's
  // top layer renders level, so only the face's shading, cos^k of its angle to the optical axis,
  // shows how far it is turned. The part's face in the top layer turned by the bellows' tilt,
  // under the light's fall-off at the field's corners, less the noise's allowance
  // (`holdsite design-filter --hand vacuum`).
  double face_T = 179.2;
  void validate() const;  // throws ConfigError naming the key
  // T in the score's units (a block's sum of grey levels), rounded up: the peak list compares integers.
  std::int32_t threshold_sum() const;
  // face_T in the same units, rounded up.
  std::int32_t face_threshold_sum() const;
};

class CupFilter {
 public:
  static constexpr std::int64_t kRejected = -1;  // not one flat, unbroken surface

  // Allocates every buffer; the per-frame calls allocate nothing. Throws ConfigError when the
  // lip does not fit the image or the stride is below 1.
  CupFilter(const CupWindow& window, int image_width, int image_height, int stride);

  // Incremental, as PJFilter: begin() starts a frame, step() computes the next output row and
  // returns false when every row is done. The image must stay valid until the last step.
  void begin(Gray8View image);
  bool step();
  bool done() const { return next_row_ >= grid_.height; }
  int rows_ready() const { return next_row_; }
  template <typename T>
  void run(ImageView<T> image) {
    begin(image);
    while (step()) {
    }
  }

  const CupWindow& window() const { return window_; }
  const Grid& grid() const { return grid_; }
  int image_width() const { return width_; }
  int image_height() const { return height_; }
  // Scores on the grid, row-major, grid().width per row: the worst block's sum, or kRejected.
  const std::int64_t* score() const { return score_.data(); }
  // The running sums of the whole image (rows the output rows did not reach integrated now), and
  // the operations that cost; then box() reads any square of it.
  std::uint64_t integrate_all();
  // The sum of I over the size × size square whose top-left pixel is (x0, y0), inside the image
  // and the rows integrated.
  std::int64_t box_sum(int x0, int y0, int size) const { return box(s1_, x0, y0, size); }
  Gray8View image() const { return image_; }
  // The score of the lip centred on pixel (x, y), as a grid cell's (kRejected where the lip
  // leaves the image or the rows integrated); costs what a cell costs.
  std::int64_t score_at(int x, int y) const;
  // Additions, subtractions and multiplications since begin(); deterministic for an image size.
  std::uint64_t ops() const { return ops_; }

 private:
  void integrate_to(int rows);
  std::int64_t cell(int left, int top) const;  // the lip's square whose top-left pixel is (left, top)
  std::int64_t box(const std::vector<std::int64_t>& s, int x0, int y0, int size) const;

  CupWindow window_;
  Grid grid_;
  int width_, height_;
  std::vector<std::int64_t> s1_, s2_;  // (width+1) × (height+1) running sums of I and I², row 0 and column 0 zero
  std::vector<std::int64_t> score_;
  Gray8View image_;
  int rows_integrated_ = 0;
  int next_row_ = 0;
  std::uint64_t ops_ = 0;
};

}  // namespace holdsite
