// The calibration file (`holdsite calibrate` writes it, `[calibration] file` loads it): each
// bin's two-plane camera model with its residuals and the camera it was made for. Text, one
// "key value" per line, a CameraModel block per camera (CameraModel::save):
//
//   holdsite_calibration 1
//   date 2026-12-17T06:40:00Z
//   camera A
//   image_size 128 128
//   pose_fingerprint 0123456789abcdef     (what the cell publishes: camera_info_t)
//   residual_px 0.031 0.029               (planes 0 and 1; RMS, for the reader: the model's own
//   residual_mm 0.087 0.082                rms line is what the bound is checked on)
//   camera_model 1 ... end camera_model
//   camera B
//   ...
#pragma once

#include <string>

#include "holdsite/control/camera_model.hpp"

namespace holdsite {

// A calibration whose RMS residual on either plane exceeds this (in pixels of its camera) is
// refused: the sim's held target fits to about 0.1 px (0.28 mm), a target seen through a part or a
// mismatched dot grid to a pixel or more.
inline constexpr double kMaxCalibrationResidualPx = 0.25;

struct CameraCalibration {
  int width = 0, height = 0;       // image size, pixels
  std::string pose_fingerprint;    // camera_info_t.pose_fingerprint
  CameraModel model;
  // RMS residual of plane p in pixels: the model's robot-frame RMS over its scale at the image centre.
  double residual_px(int plane) const;
  double residual_mm(int plane) const { return 1e3 * model.rms_residual(plane); }
};

struct CalibrationFile {
  std::string date;  // ISO 8601, UTC
  CameraCalibration camera[2];

  std::string to_text() const;
  // Throws ConfigError "calibration file SOURCE: ..." (a line that is not what it should be, a
  // camera missing, a residual over kMaxCalibrationResidualPx).
  static CalibrationFile from_text(const std::string& text, const std::string& source);
  static CalibrationFile read(const std::string& path);
  // "" when camera `bin` of this file is the camera described (image size, pose fingerprint;
  // an empty fingerprint is not compared), else what differs, in words.
  std::string mismatch(int bin, int width, int height, const std::string& pose_fingerprint) const;
};

std::string utc_now_iso8601();

}  // namespace holdsite
