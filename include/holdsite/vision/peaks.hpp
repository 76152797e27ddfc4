// The paper's ordered list of peaks (the paragraph after its Eq. 27).
//
// The magnitude image is scanned in row-major order. The list holds at most S entries sorted by
// magnitude, strongest first. A candidate is rejected if it is below T, if the list is full and
// it is not stronger than the weakest entry, or if it lies closer than D to an entry at least as
// strong; otherwise it is inserted below every entry at least as strong (so ties go to the site
// scanned first), every weaker entry closer than D to it is removed, and the list is cut to S.
// Sites masked by the failure memory are skipped before insertion. Integers only.
#pragma once

#include <cstdint>

#include "holdsite/vision/pj_filter.hpp"

namespace holdsite {

struct Peak {
  std::int32_t magnitude = 0;  // numerator units (see pj_filter.hpp)
  int x = 0, y = 0;            // input pixels
};

class PeakList {
 public:
  static constexpr int kMaxS = 64;

  // threshold: minimum magnitude in numerator units; min_dist2: squared distance below which a
  // candidate is "closer than D" (the smallest integer >= D², so d² < min_dist2 ⇔ d < D).
  void configure(int S, std::int32_t threshold, std::int64_t min_dist2);
  void clear() { count_ = 0; }
  // Offers one candidate; returns the number of elementary operations it cost.
  std::uint32_t offer(std::int32_t magnitude, int x, int y);
  // Scans one grid row of a magnitude image (mask may be null; non-zero mask cells are skipped).
  // Returns the operations it cost.
  std::uint64_t scan_row(const std::int32_t* magnitude_row, const std::uint8_t* mask_row,
                         const Grid& grid, int row);
  // The same, given the row's largest value: a row whose largest value is below the list's floor
  // (T, or the weakest entry of a full list) offers nothing, which costs its cells one operation
  // each, as the scan counts them, without reading them.
  std::uint64_t scan_row(const std::int32_t* magnitude_row, const std::uint8_t* mask_row,
                         const Grid& grid, int row, std::int32_t row_max) {
    const std::int32_t floor = count_ == S_ ? mag_[kOff + count_ - 1] + 1 : threshold_;
    if (row_max < floor) return static_cast<std::uint64_t>(grid.width);
    return scan_row(magnitude_row, mask_row, grid, row);
  }

  int size() const { return count_; }
  Peak operator[](int i) const {
    const std::int32_t p = xy_[kOff + i];
    return Peak{mag_[kOff + i], p & 0xFFFF, p >> 16};
  }
  int capacity() const { return S_; }
  friend struct PeakListKernels;  // peaks.cpp: the scan and insertion, per instruction set
  std::int32_t threshold() const { return threshold_; }

 private:
  // Structure of arrays, padded to whole 8-lane vectors: a candidate is tested against every
  // entry at once. Positions are packed, x in the low 16 bits and y in the high (both at most
  // 32767, make_grid), so that one 16-bit subtraction and one multiply-add give d². Entry i is
  // at index kOff + i: the vector before entry 0 lets an insertion read "the entry below" for
  // every lane, entry 0 included.
  static constexpr int kOff = 8;
  static constexpr int kPad = kOff + kMaxS + 16;
  alignas(32) std::int32_t mag_[kPad] = {};
  alignas(32) std::int32_t xy_[kPad] = {};
  int count_ = 0;
  int S_ = 5;
  std::int32_t threshold_ = 1;
  std::int64_t min_dist2_ = 0;
};

}  // namespace holdsite
