// The robot, hand and camera the controller drives, as numbers: one source for the simulated
// cell's defaults (sim/include/holdsite/sim/cell.hpp) and the ranges of the controller's keys
// (the key table, src/control/config.cpp), so that a setting the hand cannot carry out is refused
// when the file is loaded, not by the robot at every attempt.
#pragma once

namespace holdsite::robot_spec {

// Hand (per finger).
constexpr double kMaxOpening = 0.030;        // m: 1.5 × the connecting rod's 20 mm shaft
constexpr double kWidestHand = 0.2;          // m: the widest hand a cell may be given (hand.max_opening < this)
constexpr double kGripForceMax = 60.0;       // N: the hand's rated force; close() refuses more
constexpr double kGripForceDefault = 40.0;   // N

// Arm.
constexpr double kGuardedSpeedMax = 0.1;     // m/s along the guarded direction
constexpr double kVmax[3] = {0.5, 0.5, 0.3};          // m/s per slide
constexpr double kEnvelopeLo[3] = {0.05, 0.05, 0.015};  // m: TCP targets outside are refused
constexpr double kEnvelopeHi[3] = {1.15, 0.95, 0.60};

// Camera and images.
constexpr int kMinImageSide = 16;
// Pixels: a 4096² frame is 16 MB, and the vision task holds three plus the detector's integral
// image (4 bytes a pixel): about 130 MB, the most a session may take for its images.
constexpr int kMaxImageSide = 4096;

// Parts: at most this many in one load of one bin (the drop grid above a bin holds no more).
constexpr int kMaxPartsPerLoad = 200;

}  // namespace holdsite::robot_spec
