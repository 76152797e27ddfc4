// The bin as the controller knows it: its floor (cell.bin_center, bin_size, floor_z) and its
// sloped walls (wall_height, wall_slope_deg), seen through the bin's calibrated camera model.
// Nothing of the simulated cell is read.
#pragma once

#include <cstdint>
#include <vector>

#include "holdsite/control/camera_model.hpp"
#include "holdsite/control/controller_config.hpp"
#include "holdsite/vision/pj_filter.hpp"

namespace holdsite {

// How far (m) the floor-level point of pixel (u, v)'s line of sight lies beyond the bin floor's
// edge: negative over the floor (minus the distance to the nearest edge), positive over a wall.
double beyond_floor_edge(const ControllerConfig& config, const CameraModel& camera, int bin, double u, double v);

// The wall band of `bin` for the detector's `grid` (one byte per cell, 1 = in the band): the
// cells whose PJ window, reaching `reach_px` pixels from its centre at any angle, may read the
// walls (the window's centre less than reach_px × the image scale inside the floor's edge, or
// over a wall). Detector::set_wall_band says what the detector does there. Empty when
// [cell] wall_band is off. Throws ConfigError for an uncalibrated camera.
std::vector<std::uint8_t> wall_band(const ControllerConfig& config, const CameraModel& camera, int bin, const Grid& grid,
                                    int reach_px);

}  // namespace holdsite
