#include "holdsite/control/bin_model.hpp"

#include <algorithm>
#include <cmath>

#include "holdsite/control/designed.hpp"
#include "holdsite/error.hpp"

namespace holdsite {

double beyond_floor_edge(const ControllerConfig& config, const CameraModel& camera, int bin, double u, double v) {
  const auto& cell = config.cell;
  const auto p = camera.point_at_z(u, v, cell.floor_z);
  return std::max(std::abs(p[0] - cell.bin_center[bin][0]), std::abs(p[1] - cell.bin_center[bin][1])) - cell.bin_size / 2;
}

std::vector<std::uint8_t> wall_band(const ControllerConfig& config, const CameraModel& camera, int bin, const Grid& grid,
                                    int reach_px) {
  if (!config.cell.wall_band) return {};
  if (!camera.valid()) throw ConfigError("the bin model's wall band needs a calibrated camera");
  // The scale on the floor, where the step from floor to wall is.
  const double reach = reach_px * image_scale_at(camera, config.image_width, config.image_height, config.cell.floor_z);
  std::vector<std::uint8_t> cells(static_cast<std::size_t>(grid.size()), 0);
  for (int j = 0; j < grid.height; ++j)
    for (int i = 0; i < grid.width; ++i)
      cells[static_cast<std::size_t>(j) * grid.width + i] = beyond_floor_edge(config, camera, bin, grid.x(i), grid.y(j)) > -reach;
  return cells;
}

}  // namespace holdsite
