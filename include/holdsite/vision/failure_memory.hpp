// Failure memory: where grasps failed, holdsite detection is inhibited for a while.
//
// A failed attempt at (x, y) (input pixels) inhibits the disc of radius r around it for the next
// K images of that bin. A failure within r of a remembered site counts for the nearest such site;
// a site that has failed n times is inhibited for good until clear(). A failure that counts for a
// site but lies more than r/2 from it is also remembered where it happened, with the site's
// count: the site's disc may not reach a peak a pixel or two beyond it (the grid's stride, the
// refined centre's shift), and that holdsite would come back image after image however often it
// failed. So a false holdsite (a reflection on an empty bin's floor, say) can never hold the
// cell forever. One memory per bin.
//
// Fixed capacity, no allocation after construction. When it is full, the entry nearest to
// expiring (inactive ones first) is replaced; if every entry is permanent the new failure is dropped and counted in
// dropped(), so an overflow is never silent.
#pragma once

#include <cstdint>
#include <vector>

#include "holdsite/vision/pj_filter.hpp"

namespace holdsite {

// [memory] of cell.toml (what each key means: the key table in src/control/config.cpp).
struct FailureMemoryConfig {
  double radius = 6.0;   // r
  int images = 3;        // K
  int max_failures = 2;  // n
  int capacity = 64;
  void validate() const;
};

struct FailureSite {
  int x = 0, y = 0;
  int failures = 0;
  int images_left = 0;  // images still inhibited (ignored when permanent)
  bool permanent = false;
  bool active() const { return permanent || images_left > 0; }
};

class FailureMemory {
 public:
  explicit FailureMemory(const FailureMemoryConfig& config = {});

  // Records a failed grasp at (x, y); returns true if the site is now inhibited for good.
  bool record_failure(int x, int y);
  // One image of the bin has been analysed with the current inhibitions: count it down.
  void advance();
  void clear();
  // Replaces the contents with `sites` (a checkpoint's); throws std::invalid_argument if they do
  // not fit the capacity.
  void restore(const std::vector<FailureSite>& sites, std::uint64_t dropped);

  bool inhibited(int x, int y) const;
  // Marks with 1 every grid cell inside an active disc (mask has grid.size() cells, zeroed here).
  // Returns the number of operations it cost.
  std::uint64_t rasterize(const Grid& grid, std::uint8_t* mask) const;

  int size() const { return count_; }
  const FailureSite& site(int i) const { return sites_[static_cast<std::size_t>(i)]; }
  int active_count() const;
  std::uint64_t dropped() const { return dropped_; }
  const FailureMemoryConfig& config() const { return config_; }

 private:
  bool insert(const FailureSite& fresh);  // a new entry (replacing the one nearest expiry when full)

  FailureMemoryConfig config_;
  std::int64_t radius2_;  // floor(r²): d² <= radius2_ ⇔ d <= r for integer d²
  std::int64_t centre2_;  // floor(r²/4): a failure this near a site is that site's, in place
  std::vector<FailureSite> sites_;
  int count_ = 0;
  std::uint64_t dropped_ = 0;
};

}  // namespace holdsite
