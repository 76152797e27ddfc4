#include "holdsite/control/designed.hpp"

#include <cmath>

#include "holdsite/error.hpp"

namespace holdsite {

double image_scale_at(const CameraModel& camera, int width, int height, double z) {
  const double u = (width - 1) / 2.0, v = (height - 1) / 2.0;
  const auto a = camera.point_at_z(u - 1, v, z), b = camera.point_at_z(u + 1, v, z);
  const auto c = camera.point_at_z(u, v - 1, z), d = camera.point_at_z(u, v + 1, z);
  const double jxu = (b[0] - a[0]) / 2, jyu = (b[1] - a[1]) / 2, jxv = (d[0] - c[0]) / 2, jyv = (d[1] - c[1]) / 2;
  return std::sqrt(std::abs(jxu * jyv - jxv * jyu));
}

int section_half_rows(double length_mm, double m_per_px) {
  // Rows either way of the centre that cover half the length (0: off).
  return length_mm > 0 ? static_cast<int>(std::ceil(length_mm * 1e-3 / 2 / m_per_px - 1e-9)) : 0;
}

bool left_to_cup(const ControllerConfig& config, const std::string& part) {
  const models::PartSection* s = models::find_part(part);
  return s != nullptr && config.arm.both() && !config.arm.vacuum() && s->width >= config.arm.open_width;
}

std::vector<DesignedFilter> designed_filters(const ControllerConfig& config, const CameraModel& camera) {
  if (!camera.valid()) throw ConfigError("the designed rescoring filters need a calibrated camera");
  std::vector<DesignedFilter> out;
  // Both tools: the jaws' list is rescored for the parts the jaws can close on; a wider one (the
  // cylinder) is the cup's, whose own filter ranks its sites. With [rescore] veto_wide its filter
  // scores the jaws' candidates too, to leave those most like it to the cup; a bin of wide parts
  // alone gets no jaw attempt at all (Cycle's jaws_fit_), so no filter.
  bool holdable = false;
  for (const std::string& part : config.rescore.parts) holdable = holdable || !left_to_cup(config, part);
  for (const std::string& part : config.rescore.parts) {
    const models::PartSection* s = models::find_part(part);
    if (!s) throw ConfigError("rescore.parts: unknown part type \"" + part + "\"");
    const bool wide = left_to_cup(config, part);
    if (wide && !(config.rescore.veto_wide && holdable)) continue;
    const double m_per_px = image_scale_at(camera, config.image_width, config.image_height, config.cell.floor_z + s->height);
    const int size = std::max(config.image_width, config.image_height);
    // The jaws' holdsites of the hand in use; a baseline's sites for the vacuum cup are re-ranked by
    // the filter of the narrowest jaws that open wider than the section (the cup's own filter is
    // [detector] method = "cup", which is not rescored).
    double opening = config.arm.open_width, thickness = config.arm.finger_size[0], width = config.arm.finger_size[1];
    if (config.arm.vacuum() || wide) {
      const models::HandModel* jaws = nullptr;
      for (const models::HandModel* h : models::kHands)
        if (h->kind == models::HandKind::Jaws && h->open_width >= s->width && (!jaws || h->open_width < jaws->open_width)) jaws = h;
      if (!jaws) throw ConfigError("rescore.parts: no jaws open wide enough for \"" + part + "\" to design the vacuum cup's stand-in filter");
      opening = jaws->open_width, thickness = jaws->finger_thickness, width = jaws->finger_width;
    }
    DesignGeometry g = DesignGeometry::of(part, opening, m_per_px, size, config.camera_kind == CameraKind::Depth);
    g.finger_thickness = thickness, g.finger_width = width;
    out.push_back(design_filter(g));
  }
  return out;
}

FingerFootprint finger_footprint(const ControllerConfig& config, const CameraModel& camera) {
  FingerFootprint f;
  const ArmMotion& arm = config.arm;
  if (!config.detector.footprint_check || config.detector.rank != Rank::Clearance || arm.vacuum() ||
      config.vision_method != ProposerMethod::Pj)
    return f;
  if (!camera.valid()) throw ConfigError("the finger footprints need a calibrated camera");
  const models::HandModel* hand = models::find_hand(arm.hand);
  if (!hand) throw ConfigError("arm.hand: unknown hand \"" + arm.hand + "\"; expected one of " + models::hand_names());
  // The proximity beam trips with the palm proximity_range over the surface, the fingertips
  // (finger_size[2] below the palm) that much less below it: what they meet above that stops the
  // guarded move short (an OVERLOAD). The grasp_depth that follows is no part of it: that move
  // closes where it is stopped. (With it, a rod lying across another, whose top is one shaft
  // height, 12 mm, below, was blocked about half the time; tuning seeds, docs/results.md.)
  const double insertion = arm.finger_size[2] - hand->proximity_range;
  const double m_per_px = image_scale_at(camera, config.image_width, config.image_height, config.cell.floor_z);
  f.inner = arm.open_width / 2 / m_per_px;
  f.thickness = arm.finger_size[0] / m_per_px;
  f.width = arm.finger_size[1] / m_per_px;
  f.insertion = insertion * 1e3;
  // Intensity: the light's fall-off with depth of the image model the designed filters use too.
  f.falloff = config.camera_kind == CameraKind::Depth ? 0.0 : models::kCw * 1e3;
  return f;
}

std::string install_finger_footprint(const ControllerConfig& config, const CameraModel& camera, int bin, VisionTask& vision) {
  try {
    if (!vision.set_footprint(bin, finger_footprint(config, camera))) return vision.error();
  } catch (const ConfigError& e) {
    return std::string("[detector] footprint_check for camera ") + (bin ? "B" : "A") + ": " + e.what();
  }
  return "";
}

std::string install_designed_filters(const ControllerConfig& config, const CameraModel& camera, int bin, VisionTask& vision) {
  // The cup's sites are ranked by its own filter, designed from the same models (design-filter --hand vacuum).
  if (!config.rescore.designed() || config.vision_method == ProposerMethod::Cup) return "";
  std::vector<Rescorer> filters;
  std::vector<VisionTask::FilterInfo> info;
  try {
    for (const DesignedFilter& f : designed_filters(config, camera)) {
      filters.emplace_back(f.templ, f.rows, f.cols, config.rescore.score.value_or(RescoreScore::NCC));
      // The height image is in counts of depth_mm_per_count mm.
      if (config.camera_kind == CameraKind::Depth) {
        const double counts = 1.0 / config.detector.depth_mm_per_count;
        const int half = section_half_rows(config.rescore.section_length, f.m_per_px);
        if (config.rescore.jaw_clearance > 0 || half > 0) filters.back().set_jaw_check(f.W, f.Lm, f.Lp, config.rescore.jaw_clearance * counts);
        filters.back().set_section_check(half, config.rescore.section_drop * counts);
      }
      info.push_back({f.part, f.m_per_px, left_to_cup(config, f.part)});
    }
  } catch (const ConfigError& e) {
    return std::string("[rescore] designed filters for camera ") + (bin ? "B" : "A") + ": " + e.what();
  }
  if (!vision.set_rescorers(bin, std::move(filters), std::move(info))) return vision.error();
  return "";
}

}  // namespace holdsite
