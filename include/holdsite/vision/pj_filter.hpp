// The parallel-jaw (PJ) matched filter at 0° and 90°, by running sums (the paper's Eqs. 21–27).
//
// Window (W, L_m, L_p) in input pixels: along the jaws' closing direction a "plus" band of L_p
// pixels (the part between the jaws) flanked by two "minus" bands of L_m pixels (where the jaws
// go down); W pixels across. W and L_p are odd, so the window has a centre pixel, to which the
// response is assigned. The 0° filter R0 has its bands along x (it is the paper's "vertical"
// image V: column sums B, then plus and minus sums along the row); R90 is the same with rows and
// columns swapped (the paper's H).
//
// Fixed point. With P the plus-band sum and Msum the sum of both minus bands, the filter value
// in gray levels is mean(plus) − mean(minus) = (2·L_m·P − L_p·Msum) / (2·W·L_m·L_p). The
// integer numerator r = 2·L_m·P − L_p·Msum is what the pipeline stores ("numerator units");
// `scale()` = 1 / (2·W·L_m·L_p) converts it to gray levels, exactly. Negative values are
// clipped to 0; magnitude M = R0 + R90.
//
// Running sums. The column buffer B of Eq. 21 and the band sums P, M of Eqs. 23–24 are running
// sums along columns and rows; we keep both in one integral image (a running sum in y of running
// sums in x), so each band sum is four reads whatever the window size: the cost per output pixel
// does not depend on W, L_m or L_p. The integral image is unsigned 32-bit and used modulo 2^32,
// which keeps box sums exact for any image size as long as a single box sum fits in 32 bits. For
// 8-bit input whose plus band and pair of minus bands each sum below 2^16 ((9, 4, 7): at most
// 16,065 and 18,360; (15, 6, 9): 34,425 and 45,900) the same ring is kept in 16 bits modulo 2^16,
// twice the values per vector, and R = 2·L_m·P − L_p·(O − P) is one multiply-add of 16-bit pairs
// (biased by −2^15 when a band may reach 2^15); the numerators are the same integers either way.
//
// Output grid. Responses exist only where both the 0° and 90° windows fit inside the image:
// centres at margin h = max(L_m + (L_p−1)/2, (W−1)/2) or more from every edge. With stride s the
// grid is x = h + s·i, y = h + s·j (the paper samples the output at half resolution: s = 2).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "holdsite/image.hpp"

namespace holdsite {

struct PJWindow {
  int W = 9;   // width across the closing direction, odd
  int Lm = 4;  // length of each minus band
  int Lp = 7;  // length of the plus band, odd

  int half_length() const { return Lm + (Lp - 1) / 2; }  // centre to end, along the closing axis
  int half_width() const { return (W - 1) / 2; }
  int half_plus() const { return (Lp - 1) / 2; }
  int margin() const { return half_length() > half_width() ? half_length() : half_width(); }
  std::int64_t denominator() const { return 2LL * W * Lm * Lp; }
  double scale() const { return 1.0 / static_cast<double>(denominator()); }
  // Throws ConfigError naming the offending parameter.
  void validate() const;
};

// Output-grid geometry shared by the filter, the peak list and the failure-memory mask.
struct Grid {
  int x0 = 0, y0 = 0;  // input-pixel position of grid cell (0, 0)
  int stride = 2;
  int width = 0, height = 0;  // number of cells
  int x(int i) const { return x0 + stride * i; }
  int y(int j) const { return y0 + stride * j; }
  int size() const { return width * height; }
};

// Makes the grid for an image and window; throws ConfigError if the window does not fit.
Grid make_grid(const PJWindow& window, int image_width, int image_height, int stride);

class PJFilter {
 public:
  // Allocates every buffer; nothing is allocated by the per-frame calls below.
  // `max_value` is the largest input value (255 or 65535), used to prove that no sum overflows.
  // `threads` > 1 splits the output rows into that many bands, each integrated and filtered by
  // its own thread of a pool made here (see step()).
  PJFilter(const PJWindow& window, int image_width, int image_height, int stride,
           std::uint32_t max_value = 255, int threads = 1);
  ~PJFilter();
  PJFilter(PJFilter&&) = delete;  // the pool's threads point at it
  PJFilter& operator=(PJFilter&&) = delete;
  PJFilter(const PJFilter&) = delete;
  PJFilter& operator=(const PJFilter&) = delete;

  // Incremental interface, so that the executive can run the filter in bounded slices.
  // begin() starts a frame; step() computes the next output row and returns false when every
  // row is done. The image must stay valid until the last step. With threads, a step releases
  // the next kBandRows rows of every band: the workers, woken at the frame's first step, compute
  // their bands ahead, and the step computes band 0's block and any block a worker has not begun
  // (a bounded slice of about kBandRows rows per band at most).
  void begin(Gray8View image);
  void begin(Gray16View image);
  bool step();
  bool done() const { return rows_ready() >= grid_.height && bands_done(); }
  // Rows 0 .. rows_ready() − 1 are computed (in scan order: the peak list may read them).
  int rows_ready() const { return bands_ ? band_rows_ready() : next_row_; }
  int rows_done() const { return rows_ready(); }
  int threads() const;
  static constexpr int kBandRows = 32;

  // Runs a whole frame.
  template <typename T>
  void run(ImageView<T> image) {
    begin(image);
    while (step()) {
    }
  }

  // Unclipped numerators at one input pixel of the current image (after begin()), by direct
  // summation; (x, y) must be a position where the windows fit. For grid cells the rows already
  // computed hold them (unclipped_r0/unclipped_r90).
  std::int32_t r0_at(int x, int y) const;
  std::int32_t r90_at(int x, int y) const;

  const PJWindow& window() const { return window_; }
  const Grid& grid() const { return grid_; }
  int image_width() const { return width_; }
  int image_height() const { return height_; }
  // Clipped numerator images on the grid, row-major, grid().width per row. The pipeline needs only
  // M and the unclipped values, so R0 and R90 clipped are made from the rows computed so far when
  // asked (into buffers allocated at configuration): what they point at holds this call's values.
  const std::int32_t* r0() const;
  const std::int32_t* r90() const;
  const std::int32_t* magnitude() const { return mag_.data(); }
  // The largest M of each computed row (made beside it, in the row's own thread): the peak list
  // skips a row none of whose cells reaches its floor without reading it.
  const std::int32_t* row_max() const { return row_max_.data(); }
  // The same before clipping (the angle stage reads R0 and R90 at its peaks here).
  const std::int32_t* unclipped_r0() const { return t0_.data(); }
  const std::int32_t* unclipped_r90() const { return t9_.data(); }
  // Operations executed since begin(): additions, subtractions and multiplications counted by
  // the stage that ran them. Deterministic for a given image.
  std::uint64_t ops() const { return ops_; }

 private:
  std::uint32_t box(int x0, int y0, int x1, int y1) const;  // sum over [x0,x1) × [y0,y1)
  struct Work;   // one band's integral image and row buffers
  struct Bands;  // the thread pool and its bands
  template <typename T>
  void integrate_rows_to(Work& w, int rows);
  void integrate_until(Work& w, int rows);
  void integrate16_to(Work& w, int rows);
  void compute_row(Work& w, int j);
  template <typename E>
  void compute_row_as(Work& w, int j);
  bool bands_done() const;
  int band_rows_ready() const;
  void start_frame(const std::uint8_t* src8, const std::uint16_t* src16, std::ptrdiff_t stride);
  void set_source(const std::uint8_t* src8, const std::uint16_t* src16, std::ptrdiff_t stride);

  PJWindow window_;
  Grid grid_;
  int width_, height_;
  // Integral image rows, (width+1) each, column 0 is 0, in a ring of 2·margin + 2 + stride rows
  // (pj_filter.cpp). At stride 2 each row is stored deinterleaved, even columns then odd, so
  // that the stride-2 centres read contiguous values.
  std::vector<std::uint32_t> integral_;
  std::vector<std::uint32_t> row_;                // one row's running sum, natural order
  std::vector<std::uint32_t> ring_slot_;          // buffer row r → its first entry in a ring
  // The same ring in 16 bits, used modulo 2^16, for 8-bit input when the plus band and the pair
  // of minus bands each sum below 2^16 (narrow_ok_): P and O − P stay exact, a vector holds 16 of
  // them, and R = 2·Lm·P − Lp·(O − P) is one multiply-add of 16-bit pairs.
  std::vector<std::uint16_t> integral16_;
  bool narrow_ok_ = false;
  bool narrow_bias_ = false;  // P or O − P may reach 2^15: the multiply-add's operands biased
  bool narrow_ = false;  // this frame runs in 16 bits
  mutable std::vector<std::int32_t> r0_, r90_;  // made by r0(), r90()
  std::vector<std::int32_t> mag_, row_max_;
  std::vector<std::int32_t> t0_, t9_;  // R0, R90 unclipped, on the grid
  const std::uint8_t* src8_ = nullptr;  // the frame's pixels: one of the two is set
  const std::uint16_t* src16_ = nullptr;
  std::ptrdiff_t src_stride_ = 0;
  int rows_integrated_ = 0;
  int next_row_ = 0;
  std::uint64_t ops_ = 0;
  std::unique_ptr<Bands> bands_;  // null: one thread
};

}  // namespace holdsite
