// The built-in rescoring default ([rescore] filter = "designed"): at start-up, once a bin's
// camera is calibrated, one filter per part type of [rescore] parts is designed from the part
// and hand models (holdsite/vision/design.hpp) at that camera's scale and installed in the
// vision task for that bin. Nothing is read from a file or from the simulated cell.
#pragma once

#include <string>
#include <vector>

#include "holdsite/control/camera_model.hpp"
#include "holdsite/control/controller_config.hpp"
#include "holdsite/control/vision_task.hpp"
#include "holdsite/vision/design.hpp"

namespace holdsite {

// m per pixel at the image centre on the plane z (robot frame): the square root of the area a
// pixel covers there, from the calibrated model's lines of sight.
double image_scale_at(const CameraModel& camera, int width, int height, double z);

// The designed filters for `camera`: one per [rescore] parts entry, each at the scale of the
// plane where that part's top lies on the bin floor (cell.floor_z + the section's height), under
// the hand opened to [arm] open_width, in gray levels or, for a depth camera ([camera] kind), in
// height (DesignGeometry::height). Throws ConfigError (an uncalibrated camera, an opening
// narrower than a section).
std::vector<DesignedFilter> designed_filters(const ControllerConfig& config, const CameraModel& camera);
// With both tools, a part type the jaws cannot close on (as wide as their opening or wider: the
// cylinder), which the cup takes: its filter, designed for the narrowest jaws that could, is one
// of the jaws' only as a veto ([rescore] veto_wide; VisionTask::FilterInfo::veto).
bool left_to_cup(const ControllerConfig& config, const std::string& part);
// [rescore] section_length as rows either way of a candidate's centre at `m_per_px` (0: off).
int section_half_rows(double length_mm, double m_per_px);

// The jaws' finger footprints for `camera`'s frames (Detector::set_footprint): the fingers of
// [arm] finger_size at [arm] open_width, in pixels at the scale of the plane the fingertips reach
// under a part lying on the floor, and their insertion below the surface the proximity sensor
// stops over when it trips (the finger's length less the hand's proximity range) in mm, and
// on an intensity camera the image model's fall-off c_w. Off (a default FingerFootprint) unless
// [detector] footprint_check is set, the rank is clearance, the proposer is PJ and the hand has jaws. Throws ConfigError (an uncalibrated camera, an unknown hand).
FingerFootprint finger_footprint(const ControllerConfig& config, const CameraModel& camera);

// Designs `bin`'s filters and installs them in `vision` (scored with [rescore] score, ncc unless
// set). Does nothing unless [rescore] filter is "designed". Returns "" or why it could not.
std::string install_designed_filters(const ControllerConfig& config, const CameraModel& camera, int bin, VisionTask& vision);
// Sizes `bin`'s finger footprints (finger_footprint) and installs them in `vision`; "" or why not.
std::string install_finger_footprint(const ControllerConfig& config, const CameraModel& camera, int bin, VisionTask& vision);

}  // namespace holdsite
