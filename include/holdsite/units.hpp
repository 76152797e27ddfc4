// π and the unit conversions every layer uses: degrees ↔ radians (angles are degrees in the
// vision and in JSON, radians in messages and the sim) and µs ↔ s (every utime is µs of simulated
// time, configuration and statistics are in seconds). Each is written once, here, so that the same
// quantity converts to the same bits everywhere (the seeds' determinism depends on it).
#pragma once

#include <cmath>
#include <cstdint>

namespace holdsite {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kDegPerRad = 180.0 / kPi;

constexpr double deg_to_rad(double deg) { return deg * kPi / 180.0; }
constexpr double rad_to_deg(double rad) { return rad * 180.0 / kPi; }

constexpr double utime_to_seconds(std::int64_t utime) { return static_cast<double>(utime) * 1e-6; }
// Rounded to the nearest µs.
inline std::int64_t seconds_to_utime(double seconds) { return static_cast<std::int64_t>(std::llround(seconds * 1e6)); }

}  // namespace holdsite
