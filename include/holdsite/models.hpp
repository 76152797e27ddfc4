// The cell's models that both the simulated world and the controller know: the parts' graspable
// sections, the hands and the image model (paper Eqs. 11-12). One source: the sim builds
// its parts, hand and renderer from these numbers (sim/cell.cpp, sim/include/holdsite/sim/cell.hpp),
// and the controller designs its rescoring filters from them (holdsite/vision/design.hpp). The
// controller reads nothing of the sim's state; what it is told about a session (the part types in
// the bins, [rescore] parts) comes from its configuration.
#pragma once

#include <string>

namespace holdsite {
namespace models {

// The graspable section of a part: the width the jaws close on, its height, its cross-section
// (a flat-topped box, or a cylinder's round profile), and the part's base reflectance c.
enum class SectionShape { Box, Round };
struct PartSection {
  const char* name;
  double width, height;  // m
  SectionShape shape;
  double reflectance;
  // m along the section's axis where the part's top is one straight line the vacuum cup is aimed
  // along (the cylinder's whole length; 0: none, the rods' and yokes' tops are too narrow to seal)
  double top_length = 0.0;
};

// A connecting rod's shaft is a 20 × 12 mm box between its ends; a yoke's arms are 20 mm across
// and 26 mm high; the titanium cylinder is 60 mm across.
inline constexpr PartSection kConnectingRod{"connecting_rod", 0.020, 0.012, SectionShape::Box, 0.72};
inline constexpr PartSection kYoke{"yoke", 0.020, 0.026, SectionShape::Box, 0.62};
inline constexpr PartSection kCylinder{"cylinder", 0.060, 0.060, SectionShape::Round, 0.80, 0.150};
inline constexpr const PartSection* kParts[] = {&kConnectingRod, &kYoke, &kCylinder};

// The section of the part type called `name`; nullptr for a name that is none of kParts.
inline const PartSection* find_part(const std::string& name) {
  for (const PartSection* p : kParts)
    if (name == p->name) return p;
  return nullptr;
}

// The hands, by the one set of names the cell, the controller and `holdsite design-filter` share
// ("pj", "pj-wide", "vacuum"). Sources of the numbers: docs/sim.md, "Hands" (a figure not taken
// from a datasheet is marked assumed there).
enum class HandKind { Jaws, Vacuum };
struct HandModel {
  const char* name;
  HandKind kind;
  // Jaws: the largest gap between the jaws' inner faces; the vacuum cup: its lip's diameter (the
  // footprint the controller's reach model keeps off the walls, and the OPEN width it accepts).
  double max_opening;        // m
  double open_width;         // m: the opening the controller uses for a grasp ([arm] open_width)
  // A finger's thickness (along the closing direction) and width (across it); the cup: the lip's
  // diameter both. `length`: below the palm, to the fingertips or to the relaxed cup's lip.
  double finger_thickness, finger_width, length;  // m
  double palm_length, palm_width;                 // m: along and across the closing direction
  double grip_force_max, grip_force_default;      // N per finger (jaws): rated, and the sim's close() default
  double grip_force;                              // N per finger: what the controller closes with ([arm] grip_force)
  double finger_speed;                            // m/s, each finger (jaws)
  double proximity_range;    // m: palm-to-surface distance at which the proximity sensor trips
  // The vacuum cup (zero for jaws).
  double effective_diameter; // m: of the area the vacuum pulls on (inside the lip's sealing edge)
  double vacuum_kpa;         // kPa below ambient under a sealed lip
  double bellows_stroke;     // m: the bellows compresses this far along the ram
  double bellows_tilt_deg;   // degrees: the most a sealed surface may face away from the cup's axis
  double lip_compliance;     // m: the most the surface under the lip may deviate from a plane (peak to valley)
  double lip_stretch;        // m: a sealed lip leaks when any point of it is pulled this far off the surface
};

// Today's hand: 30 mm, 1.5 × the connecting rod's 20 mm shaft (never two shafts); the fingers fit
// the PJ filter's minus band (thickness) and window width W (width).
inline constexpr HandModel kHandPj{"pj", HandKind::Jaws, 0.030, 0.030, 0.008, 0.016, 0.045, 0.06, 0.03, 60.0, 40.0, 60.0, 0.05, 0.037,
                                   0, 0, 0, 0, 0, 0};
// A parallel-jaw gripper of the DH-Robotics AG-95 class (95 mm stroke, 45-160 N, 0.7 s to open
// or close), opened to 72 mm for the 60 mm cylinders.
// Its proximity sensor trips with the fingertips 26 mm below the surface it sees: with the
// controller's 4 mm grasp_depth they close at a 60 mm cylinder's equator, not over its top. The
// controller closes with 40 N a finger (80 N in all, inside the rated 45-160 N): twice what holds
// the 18 N cylinder; 80 N a finger pressed it into the floor so hard that every lift began above
// the overload limit.
inline constexpr HandModel kHandPjWide{"pj-wide", HandKind::Jaws, 0.095, 0.072, 0.010, 0.020, 0.050, 0.125, 0.040, 80.0, 40.0, 40.0, 0.068,
                                       0.024, 0, 0, 0, 0, 0, 0};
// A 30 mm bellows suction cup (Schmalz SPB2-30 class) on the same Z ram, rated as Schmalz rates
// holding force (F = Δp·A at 60 % vacuum): 60 kPa over a 26 mm effective diameter, 31.9 N.
inline constexpr HandModel kHandVacuum{"vacuum", HandKind::Vacuum, 0.030, 0.030, 0.030, 0.030, 0.045, 0.06, 0.03, 0, 0, 0, 0, 0.047,
                                       0.026, 60.0, 0.010, 20.0, 0.005, 0.0015};
inline constexpr const HandModel* kHands[] = {&kHandPj, &kHandPjWide, &kHandVacuum};

// The hand model called `name`; nullptr for a name that is none of kHands.
inline const HandModel* find_hand(const std::string& name) {
  for (const HandModel* h : kHands)
    if (name == h->name) return h;
  return nullptr;
}
// "pj, pj-wide, vacuum": for error messages.
inline std::string hand_names() {
  std::string s;
  for (const HandModel* h : kHands) s += (s.empty() ? "" : ", ") + std::string(h->name);
  return s;
}
// Both tools in one cell ("both"): a quick-change tool changer with a two-nest tool stand. The
// jaws (kHandPj) and the cup (kHandVacuum) share the palm (60 × 30 mm) and the 45 mm from palm to
// fingertips or lip, so one tool plate fits either; the one mounted is the one whose physics acts.
// The stand is between the receiving sites, out of both cameras' views; a change there puts the
// mounted tool into its nest and takes the other (docs/sim.md, "Both tools": where the times come
// from, the assumed ones marked).
inline constexpr const char* kBothHands = "both";
inline constexpr const HandModel* kChangerTools[2] = {&kHandPj, &kHandVacuum};
inline constexpr double kToolStation[3] = {0.60, 0.80, 0.20};  // m: the TCP's pose for a change (wrist 0)
inline constexpr double kToolUnlockSeconds = 0.5;   // s: the changer's piston releases the tool plate (assumed)
inline constexpr double kToolLockSeconds = 0.5;     // s: and locks the other (assumed)
inline constexpr double kToolNestShiftSeconds = 1.0;  // s: out of one nest, 0.1 m across, into the other (assumed)
inline constexpr double kToolChangeSeconds = kToolUnlockSeconds + kToolNestShiftSeconds + kToolLockSeconds;
// The changer's tool by name ("pj" 0, "vacuum" 1); -1 for any other.
inline int changer_tool(const std::string& name) {
  for (int t = 0; t < 2; ++t)
    if (name == kChangerTools[t]->name) return t;
  return -1;
}

// The vacuum cup's holding force, N: Δp times the effective area.
inline double suction_force(const HandModel& h) {
  const double r = h.effective_diameter / 2;
  return h.vacuum_kpa * 1e3 * 3.14159265358979323846 * r * r;
}

// The default hand's fingers, m (the designed filters of the default hand).
inline constexpr double kFingerThickness = kHandPj.finger_thickness;
inline constexpr double kFingerWidth = kHandPj.finger_width;

// Image model: gray = 255·gain·L·c·cos^k(a)·exp(−3 d / c_w), then a Gaussian defocus of
// kBlurSigma128 pixels on a 128-pixel image of the 0.36 m floor: kBlurSigmaM on the floor, a
// property of the lens, the same in metres whatever the image size and the field.
inline constexpr double kGain = 1.15;
inline constexpr double kCosExponent = 2.0;
inline constexpr double kCw = 0.10;  // m
inline constexpr double kBlurSigma128 = 0.6;
inline constexpr double kBlurSigmaM = kBlurSigma128 * 0.36 / 128;  // 1.69 mm

}  // namespace models
}  // namespace holdsite
