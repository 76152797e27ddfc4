#include "holdsite/vision/detector_config.hpp"

#include <cmath>
#include <cstring>
#include <string>

#include "holdsite/error.hpp"
#include "holdsite/vision/peaks.hpp"

namespace holdsite {

void DetectorConfig::validate() const {
  window.validate();
  if (S < 1 || S > PeakList::kMaxS)
    throw ConfigError("S (number of holdsites) must be in 1.." + std::to_string(PeakList::kMaxS) +
                      ", got " + std::to_string(S));
  if (!(T > 0.0) || !std::isfinite(T))
    throw ConfigError("T (threshold, gray levels) must be a finite number > 0, got " + std::to_string(T));
  if (!(D >= 0.0) || !std::isfinite(D) || D > 1e6)
    throw ConfigError("D (minimum distance, pixels) must be a finite number >= 0, got " + std::to_string(D));
  if (stride < 1 || stride > 16) throw ConfigError("stride must be in 1..16, got " + std::to_string(stride));
  if (!(depth_mm_per_count > 0.0) || !(depth_mm_per_count <= 10.0))
    throw ConfigError("depth_mm_per_count (16-bit depth, mm per count) must be in (0, 10], got " + std::to_string(depth_mm_per_count));
  if (candidates < 1 || candidates > PeakList::kMaxS)
    throw ConfigError("candidates (peaks re-ranked by clearance) must be in 1.." + std::to_string(PeakList::kMaxS) +
                      ", got " + std::to_string(candidates));
  if (!std::isfinite(footprint_margin) || std::abs(footprint_margin) > 100.0)
    throw ConfigError("footprint_margin (mm) must be within ±100, got " + std::to_string(footprint_margin));
  cup.validate();
  if (threads < 0 || threads > 64) throw ConfigError("threads must be in 0..64 (0: automatic), got " + std::to_string(threads));
}

const char* to_string(Rank r) { return r == Rank::Magnitude ? "magnitude" : "clearance"; }

Rank rank_from_string(const char* name) {
  if (std::strcmp(name, "magnitude") == 0) return Rank::Magnitude;
  if (std::strcmp(name, "clearance") == 0) return Rank::Clearance;
  throw ConfigError(std::string("rank must be 'magnitude' (the paper's list) or 'clearance', got '") + name + "'");
}

}  // namespace holdsite
