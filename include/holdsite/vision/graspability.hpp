// The inner loop of the graspability evaluation of Domae et al. (ICRA 2014), the published peer
// that holdsite runs as an external vision node on the depth camera. python/holdsite/graspability.py
// states the method (the hand's masks, the depth levels, the peaks) and holds this loop's NumPy
// twin (FFT convolutions); tests/vision/test_graspability.py checks that the two agree.
//
// For each depth level L and hand angle: the contact share (the part of the contact mask whose
// pixels are at or above L) times one minus the collision share (the part of the collision mask
// whose pixels are above L − insertion), at every pixel; beyond the frame no pixel is part and
// every pixel collides (the bin's walls rise there). Then each map is smoothed by a separable
// kernel, zero beyond the frame. The masks are binary; each row of a mask is summed as runs over
// the map's row prefix sums, so a pixel costs a few additions per mask row, not per mask pixel.
#pragma once

#include <cstdint>

namespace holdsite {

struct GraspabilityInput {
  const double* heights = nullptr;  // height × width, row-major, mm (higher is closer to the camera)
  int height = 0, width = 0;
  const double* levels = nullptr;  // mm
  int num_levels = 0;
  double insertion = 0;  // mm: the fingertips below the level
  // num_angles masks of mask_size × mask_size (odd), 0 or 1, centred on the hand's axis.
  const std::uint8_t* contact = nullptr;
  const std::uint8_t* collision = nullptr;
  int num_angles = 0, mask_size = 0;
  const double* kernel = nullptr;  // the 1-D smoothing kernel (odd size; {1}: none)
  int kernel_size = 0;
};

// out: num_levels × num_angles × height × width. std::invalid_argument for sizes that do not
// hold together or a mask without a pixel. Allocates its scratch (it is no Proposer slice).
void graspability_maps(const GraspabilityInput& in, float* out);

}  // namespace holdsite
