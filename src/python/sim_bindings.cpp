// holdsite._core.SimCell: the simulated cell. python/holdsite/sim.py wraps it as holdsite.sim.Cell
// (bin names, part dicts); every long call releases the GIL.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <sstream>
#include <string>

#include "holdsite/error.hpp"
#include "holdsite/robot_spec.hpp"
#include "holdsite/sim/cell.hpp"

namespace py = pybind11;
using namespace holdsite;
using namespace holdsite::sim;

namespace {

using Gil = py::call_guard<py::gil_scoped_release>;

// Every tunable number of the cell by a dotted name, for overrides and for the documentation.
std::map<std::string, double*> fields(CellConfig& c) {
  std::map<std::string, double*> f{
      {"camera.gain", &c.camera.gain}, {"camera.cos_exponent", &c.camera.cos_exponent}, {"camera.c_w", &c.camera.c_w},
      {"camera.illumination_variation", &c.camera.illumination_variation}, {"camera.blur_sigma", &c.camera.blur_sigma},
      {"camera.noise_sigma", &c.camera.noise_sigma}, {"camera.reflectance_spread", &c.camera.reflectance_spread},
      {"camera.depth_mm_per_count", &c.camera.depth_mm_per_count}, {"camera.depth_baseline", &c.camera.depth_baseline},
      {"camera.depth_focal_px", &c.camera.depth_focal_px}, {"camera.depth_subpixel", &c.camera.depth_subpixel},
      {"camera.depth_max_incidence", &c.camera.depth_max_incidence}, {"camera.field", &c.camera.field},
      {"physics.dt", &c.physics.dt}, {"physics.mu_steel", &c.physics.mu_steel}, {"physics.mu_titanium", &c.physics.mu_titanium},
      {"physics.rolling_resistance", &c.physics.rolling_resistance},
      {"physics.erp", &c.physics.erp}, {"physics.cfm", &c.physics.cfm}, {"physics.settle_speed", &c.physics.settle_speed},
      {"physics.settle_spin", &c.physics.settle_spin}, {"physics.settle_hold", &c.physics.settle_hold},
      {"physics.settle_timeout", &c.physics.settle_timeout}, {"physics.penetration_limit", &c.physics.penetration_limit},
      {"hand.max_opening", &c.hand.max_opening}, {"hand.finger_thickness", &c.hand.finger_thickness},
      {"hand.finger_width", &c.hand.finger_width}, {"hand.finger_length", &c.hand.finger_length},
      {"hand.palm_length", &c.hand.palm_length}, {"hand.palm_width", &c.hand.palm_width},
      {"hand.proximity_range", &c.hand.proximity_range}, {"hand.grasp_beam_height", &c.hand.grasp_beam_height},
      {"hand.finger_mu", &c.hand.finger_mu}, {"hand.effective_diameter", &c.hand.effective_diameter},
      {"hand.vacuum_kpa", &c.hand.vacuum_kpa}, {"hand.bellows_stroke", &c.hand.bellows_stroke},
      {"hand.bellows_tilt_deg", &c.hand.bellows_tilt_deg}, {"hand.lip_compliance", &c.hand.lip_compliance},
      {"hand.lip_stretch", &c.hand.lip_stretch},
      {"limits.wrist_vmax", &c.limits.wrist_vmax}, {"limits.wrist_amax", &c.limits.wrist_amax}, {"limits.wrist_tmax", &c.limits.wrist_tmax},
      {"limits.finger_speed", &c.limits.finger_speed}, {"limits.finger_fmax_open", &c.limits.finger_fmax_open},
      {"limits.grip_force_max", &c.limits.grip_force_max}, {"limits.grip_force_default", &c.limits.grip_force_default},
      {"limits.guarded_speed_max", &c.limits.guarded_speed_max}, {"limits.overload_force", &c.limits.overload_force},
      {"limits.position_gain", &c.limits.position_gain},
      {"envelope.wrist_lo", &c.envelope.wrist_lo}, {"envelope.wrist_hi", &c.envelope.wrist_hi}};
  for (int b = 0; b < 2; ++b) {
    FloorMark& mk = c.marks[static_cast<std::size_t>(b)];
    const std::string pre = std::string("mark_") + "ab"[b] + ".";
    f[pre + "dx"] = &mk.dx, f[pre + "dy"] = &mk.dy, f[pre + "length"] = &mk.length, f[pre + "width"] = &mk.width;
    f[pre + "angle"] = &mk.angle, f[pre + "reflectance"] = &mk.reflectance;
  }
  const char* ax = "xyz";
  for (int i = 0; i < 3; ++i) {
    const std::string a(1, ax[i]);
    f["limits.vmax_" + a] = &c.limits.vmax[static_cast<std::size_t>(i)];
    f["limits.amax_" + a] = &c.limits.amax[static_cast<std::size_t>(i)];
    f["limits.fmax_" + a] = &c.limits.fmax[static_cast<std::size_t>(i)];
    f["envelope.lo_" + a] = &c.envelope.lo[static_cast<std::size_t>(i)];
    f["envelope.hi_" + a] = &c.envelope.hi[static_cast<std::size_t>(i)];
  }
  return f;
}

// The documented range of every tunable number (sim_defaults(), docs/sim.md), checked when a cell
// is made: [lo, hi], an end open where marked. Limits of the robot and hand stay within the
// robot's own (robot_spec.hpp): a cell may be given a weaker hand, not a stronger one.
struct ParamRange {
  double lo, hi;
  bool lo_open = false, hi_open = false;
  const char* why = "";
};
const std::map<std::string, ParamRange>& param_ranges() {
  using robot_spec::kEnvelopeHi;
  using robot_spec::kEnvelopeLo;
  static const std::map<std::string, ParamRange> r = [] {
    std::map<std::string, ParamRange> m{
        {"camera.gain", {0, 10, true}}, {"camera.cos_exponent", {0, 10}}, {"camera.c_w", {0, 10, true}},
        {"camera.illumination_variation", {-1, 1, true, true}}, {"camera.blur_sigma", {0, 10}},
        {"camera.noise_sigma", {0, 255}}, {"camera.reflectance_spread", {0, 1, false, true}},
        {"camera.depth_mm_per_count", {0, 10, true, false, "the controller's [detector] depth_mm_per_count range"}},
        {"camera.depth_baseline", {0.001, 1}}, {"camera.depth_focal_px", {10, 100000}}, {"camera.depth_subpixel", {0, 10}},
        {"camera.depth_max_incidence", {0, 1.5707963267948966, true, false, "rad, up to grazing"}},
        {"camera.field", {0.1, 0.6, false, false, "m; the calibration plate (the field + 54 mm) must stay clear of the hand"}},
        {"physics.dt", {0, 0.01, true}}, {"physics.iterations", {1, 1000}}, {"physics.mu_steel", {0, 10}},
        {"physics.mu_titanium", {0, 10}}, {"physics.rolling_resistance", {0, 0.1}}, {"physics.erp", {0, 1}},
        {"physics.cfm", {0, 1}}, {"physics.settle_speed", {0, 10, true}}, {"physics.settle_spin", {0, 100, true}},
        {"physics.settle_hold", {0, 10}}, {"physics.settle_timeout", {0, 600, true, false, "10 simulated minutes"}},
        {"physics.penetration_limit", {0, 0.1, true}},
        {"hand.max_opening", {0.005, robot_spec::kWidestHand, true, true, "the widest hand a cell takes"}},
        {"hand.finger_thickness", {0.001, 0.05}}, {"hand.finger_width", {0.001, 0.1}}, {"hand.finger_length", {0.01, 0.2}},
        {"hand.palm_length", {0.01, 0.3}}, {"hand.palm_width", {0.01, 0.3}},
        {"hand.proximity_range", {0.001, 0.2}}, {"hand.grasp_beam_height", {0, 0.05}}, {"hand.finger_mu", {0, 10}},
        {"hand.effective_diameter", {0, 0.2, false, false, "the vacuum cup; 0 for jaws"}},
        {"hand.vacuum_kpa", {0, 101.325, false, true, "below ambient; 0 for jaws"}},
        {"hand.bellows_stroke", {0, 0.1}}, {"hand.bellows_tilt_deg", {0, 60, false, true}},
        {"hand.lip_compliance", {0, 0.02, false, true}}, {"hand.lip_stretch", {0, 0.02, false, true}},
        {"limits.wrist_vmax", {0, 10, true}}, {"limits.wrist_amax", {0, 100, true}}, {"limits.wrist_tmax", {0, 100, true}},
        {"limits.finger_speed", {0, 1, true}}, {"limits.finger_fmax_open", {0, 1000, true}},
        {"limits.grip_force_max", {0, 1000, true}}, {"limits.grip_force_default", {0, 1000, true}},
        {"limits.guarded_speed_max", {0, 1, true}}, {"limits.overload_force", {0, 10000, true}},
        {"limits.position_gain", {0, 1000, true}},
        {"envelope.wrist_lo", {-3.1416, 0}}, {"envelope.wrist_hi", {0, 3.1416}}};
    for (const char* b : {"mark_a.", "mark_b."}) {
      const std::string pre = b;
      m[pre + "dx"] = {-0.15, 0.15, false, false, "on the bin's floor"};
      m[pre + "dy"] = {-0.15, 0.15, false, false, "on the bin's floor"};
      m[pre + "length"] = {0, 0.4, true};
      m[pre + "width"] = {0, 0.4, true};
      m[pre + "angle"] = {-10, 10};
      m[pre + "reflectance"] = {0, 1};
    }
    const char* ax = "xyz";
    for (int i = 0; i < 3; ++i) {
      const std::string a(1, ax[i]);
      m["limits.vmax_" + a] = {0, 10, true};
      m["limits.amax_" + a] = {0, 100, true};
      m["limits.fmax_" + a] = {0, 10000, true};
      m["envelope.lo_" + a] = {0, kEnvelopeHi[i], false, false, "inside the slides' stops"};
      m["envelope.hi_" + a] = {kEnvelopeLo[i], 2.0, false, false, "inside the slides' stops"};
    }
    return m;
  }();
  return r;
}

std::string range_text(const ParamRange& r) {
  std::ostringstream o;
  o.precision(10);
  o << (r.lo_open ? "(" : "[") << r.lo << ", " << r.hi << (r.hi_open ? ")" : "]");
  if (*r.why) o << " (" << r.why << ")";
  return o.str();
}

void check_param(const std::string& key, double v) {
  const auto it = param_ranges().find(key);
  if (it == param_ranges().end()) return;
  const ParamRange& r = it->second;
  const bool ok = std::isfinite(v) && (r.lo_open ? v > r.lo : v >= r.lo) && (r.hi_open ? v < r.hi : v <= r.hi);
  if (!ok) {
    std::ostringstream o;
    o.precision(10);
    o << "cell parameter " << key << " = " << v << ": out of range; expected a number in " << range_text(r);
    throw ConfigError(o.str());
  }
}

CellConfig make_config(std::uint64_t seed, int image_size, const py::dict& params) {
  CellConfig c;
  c.seed = seed;
  if (image_size != 0) c.camera.size = image_size;  // 0: the cell's camera
  // The hand model first: the hand.* and limits.* overrides apply to it.
  if (params.contains("hand")) {
    if (!py::isinstance<py::str>(params["hand"]))
      throw ConfigError("cell parameter hand must be a hand's name (" + models::hand_names() + ", both), got " + std::string(py::repr(params["hand"])));
    c.use_hand(params["hand"].cast<std::string>());
  }
  auto f = fields(c);
  for (auto item : params) {
    const std::string key = py::str(item.first);
    if (key == "hand") continue;
    if (key == "mark_a.on" || key == "mark_b.on") {
      c.marks[key[5] == 'a' ? 0 : 1].on = item.second.cast<bool>();
      continue;
    }
    if (key == "camera.kind") {
      if (!py::isinstance<py::str>(item.second))
        throw ConfigError("cell parameter camera.kind must be \"intensity\" or \"depth\", got " + std::string(py::repr(item.second)));
      c.camera.kind = camera_kind_from_string(item.second.cast<std::string>(), "cell parameter camera.kind");
      continue;
    }
    if (key == "site.conveyor") {
      c.site_conveyor = item.second.cast<bool>();
      continue;
    }
    const auto integer = [&] {
      if (!py::isinstance<py::int_>(item.second) || py::isinstance<py::bool_>(item.second))
        throw ConfigError("cell parameter " + key + " must be an integer, got " + std::string(py::repr(item.second)));
      return item.second.cast<long long>();
    };
    if (key == "camera.size") {  // image_size as a parameter, so that a configuration can carry it (range: CellConfig::validate)
      const long long n = integer();
      if (image_size != 0 && n != image_size)
        throw ConfigError("image_size " + std::to_string(image_size) + " and cell parameter camera.size " + std::to_string(n) + " differ");
      c.camera.size = static_cast<int>(std::clamp<long long>(n, -1, 1 << 30));
      continue;
    }
    if (key == "physics.iterations") {
      const long long n = integer();
      check_param(key, static_cast<double>(n));
      c.physics.iterations = static_cast<int>(n);
      continue;
    }
    auto it = f.find(key);
    if (it == f.end()) {
      std::string known;
      for (const auto& kv : f) known += (known.empty() ? "" : ", ") + kv.first;
      throw ConfigError("unknown cell parameter '" + key + "'; known: camera.kind, camera.size, hand, physics.iterations, site.conveyor, mark_a.on, mark_b.on, " + known);
    }
    double v;
    try {
      if (py::isinstance<py::str>(item.second) || py::isinstance<py::bool_>(item.second)) throw py::cast_error();
      v = item.second.cast<double>();
    } catch (const py::cast_error&) {
      throw ConfigError("cell parameter " + key + " must be a number, got " + std::string(py::repr(item.second)));
    }
    check_param(key, v);
    *it->second = v;
  }
  c.validate();
  return c;
}

py::dict channel(const ChannelStatus& c) {
  py::dict d;
  d["id"] = c.id;
  d["state"] = to_string(c.state);
  d["reason"] = c.reason;
  return d;
}

py::dict status_dict(const RobotStatus& s) {
  py::dict d;
  d["time"] = s.time;
  d["x"] = s.x, d["y"] = s.y, d["z"] = s.z, d["wrist"] = s.wrist;
  d["gap"] = s.gap;
  d["moving"] = s.moving;
  d["proximity"] = s.proximity, d["grasp"] = s.grasp, d["overload"] = s.overload;
  d["vacuum"] = s.vacuum;
  d["hand_force"] = s.hand_force;
  d["overload_detail"] = s.overload_detail;
  d["palm_contact"] = s.palm_contact;
  d["finger_contact"] = py::make_tuple(s.finger_contact[0], s.finger_contact[1]);
  d["arm"] = channel(s.arm);
  d["gripper"] = channel(s.gripper);
  return d;
}

int bin_arg(const py::object& bin) {
  if (py::isinstance<py::str>(bin)) return bin_from_string(bin.cast<std::string>());
  if (py::isinstance<py::int_>(bin)) {
    const int b = bin.cast<int>();
    if (b == 0 || b == 1) return b;
  }
  throw ConfigError("bin must be 'A' or 'B', got " + std::string(py::repr(bin)));
}

}  // namespace

void init_sim(py::module_& m) {
  py::class_<CommandReply>(m, "CommandReply", "Whether a robot command was accepted; if not, why (nothing was executed).")
      .def_readonly("accepted", &CommandReply::accepted)
      .def_readonly("reason", &CommandReply::reason)
      .def_readonly("id", &CommandReply::id)
      .def("__bool__", [](const CommandReply& r) { return r.accepted; })
      .def("__repr__", [](const CommandReply& r) {
        return r.accepted ? "CommandReply(accepted, id=" + std::to_string(r.id) + ")" : "CommandReply(refused: " + r.reason + ")";
      });

  m.def("sim_defaults", [] {
    CellConfig c;
    py::dict d;
    for (const auto& kv : fields(c)) d[py::str(kv.first)] = *kv.second;
    d["physics.iterations"] = c.physics.iterations;
    d["site.conveyor"] = c.site_conveyor;
    d["camera.size"] = c.camera.size;
    d["camera.kind"] = to_string(c.camera.kind);
    return d;
  }, "Every tunable number of the simulated cell and its default (SI units).");
  m.def("sim_part_types", [] { return part_type_names(); });
  m.def("sim_ranges", [] {
    py::dict d;
    for (const auto& [k, r] : param_ranges()) {
      py::dict e;
      e["min"] = r.lo, e["max"] = r.hi, e["min_open"] = r.lo_open, e["max_open"] = r.hi_open, e["range"] = range_text(r);
      d[py::str(k)] = e;
    }
    return d;
  }, "The documented range of every number of sim_defaults(): {name: {min, max, min_open, max_open, range}}.");
  m.attr("SIM_MAX_PARTS_PER_LOAD") = robot_spec::kMaxPartsPerLoad;
  m.attr("SIM_MAX_IMAGE_SIDE") = robot_spec::kMaxImageSide;

  py::class_<Cell>(m, "SimCell")
      .def(py::init([](std::uint64_t seed, int image_size, const py::dict& params) {
             CellConfig c = make_config(seed, image_size, params);
             py::gil_scoped_release release;
             return std::make_unique<Cell>(c);
           }),
           py::arg("seed") = 0, py::arg("image_size") = 0, py::arg("params") = py::dict())
      .def("load", [](Cell& c, const py::object& bin, const std::vector<std::pair<std::string, int>>& parts, int pile) {
             const int b = bin_arg(bin);
             std::vector<PartCount> req;
             for (const auto& [name, n] : parts) req.push_back({part_type_from_string(name), n});
             LoadReport r;
             {
               py::gil_scoped_release release;
               r = c.load(b, req, pile);
             }
             py::dict d;
             d["bin"] = b == 0 ? "A" : "B";
             d["dropped"] = r.dropped, d["settled"] = r.settled, d["settle_time"] = r.settle_time;
             d["wall_seconds"] = r.wall_seconds, d["max_penetration"] = r.max_penetration;
             return d;
           }, py::arg("bin"), py::arg("parts"), py::arg("pile") = 0)
      .def("freeze", [](Cell& c, const py::object& bin) { c.freeze(bin_arg(bin)); }, py::arg("bin"))
      .def("save_state", [](const Cell& c) { return py::bytes(c.save_state()); })
      .def("restore_state", [](Cell& c, const py::bytes& b, const std::string& source) { return c.restore_state(std::string(b), source); },
           py::arg("state"), py::arg("source") = "state")
      .def("step", &Cell::step, Gil())
      .def("advance", &Cell::advance, py::arg("seconds"), Gil())
      .def("wait", &Cell::wait, py::arg("timeout"), Gil())
      .def_property_readonly("time", &Cell::time)
      .def("move_to", &Cell::move_to, py::arg("x"), py::arg("y"), py::arg("z"), py::arg("wrist") = 0.0, py::arg("abort_on_overload") = true)
      .def("guarded_move", &Cell::guarded_move, py::arg("direction"), py::arg("max_travel"), py::arg("speed"),
           py::arg("abort_on_overload") = true)
      .def("guarded_move_down", &Cell::guarded_move_down, py::arg("max_travel"), py::arg("speed"))
      .def("open", &Cell::open, py::arg("gap"))
      .def("close", &Cell::close, py::arg("force"))
      .def("stop", &Cell::stop)
      .def("change_tool", &Cell::change_tool, py::arg("tool"))
      .def_property_readonly("mounted_tool", [](const Cell& c) { return c.mounted_tool(); })
      .def_property_readonly("tool_changes", &Cell::tool_changes)
      .def("status", [](const Cell& c) { return status_dict(c.status()); })
      .def("parts", [](const Cell& c) {
        py::list out;
        for (const PartState& p : c.parts()) {
          py::dict d;
          d["id"] = p.id;
          d["type"] = to_string(p.type);
          d["location"] = to_string(p.location);
          d["fall_cause"] = p.fall_cause >= 0 ? py::object(py::str(to_string(static_cast<FallCause>(p.fall_cause)))) : py::object(py::none());
          d["loaded_bin"] = p.loaded_bin == 0 ? "A" : "B";
          d["position"] = py::make_tuple(p.position[0], p.position[1], p.position[2]);
          d["quaternion"] = py::make_tuple(p.quaternion[0], p.quaternion[1], p.quaternion[2], p.quaternion[3]);
          d["awake"] = p.awake;
          d["mass"] = p.mass;
          d["feature_centre"] = py::make_tuple(p.feature_centre[0], p.feature_centre[1], p.feature_centre[2]);
          d["feature_axis"] = py::make_tuple(p.feature_axis[0], p.feature_axis[1], p.feature_axis[2]);
          out.append(d);
        }
        return out;
      })
      .def("parts_in_hand", &Cell::parts_in_hand)
      .def_property_readonly("parts_in_world", &Cell::parts_in_world)
      .def("work", [](const Cell& c) {
        const Cell::Work w = c.work();
        py::dict d;
        d["steps"] = w.steps, d["contact_joints"] = w.contact_joints, d["awake_part_steps"] = w.awake_part_steps;
        return d;
      })
      .def("census", [](const Cell& c) {
        const auto n = c.census();
        py::dict d;
        for (int i = 0; i < 6; ++i) d[to_string(static_cast<Location>(i))] = n[static_cast<std::size_t>(i)];
        return d;
      })
      .def("fallen_by_cause", [](const Cell& c) {
        const auto n = c.fallen_by_cause();
        py::dict d;
        for (int i = 0; i < kFallCauses; ++i) d[to_string(static_cast<FallCause>(i))] = n[static_cast<std::size_t>(i)];
        return d;
      })
      .def("max_penetration", &Cell::max_penetration, Gil())
      .def("render", [](Cell& c, const py::object& bin, int size, bool sensor) {
             const int b = bin_arg(bin);
             Frame f;
             {
               py::gil_scoped_release release;
               f = c.render(b, size, sensor);
             }
             py::array_t<std::uint8_t> g({f.size, f.size});
             std::memcpy(g.mutable_data(), f.gray.data(), f.gray.size());
             py::array_t<float> d({f.size, f.size});
             std::memcpy(d.mutable_data(), f.depth.data(), f.depth.size() * sizeof(float));
             py::object counts = py::none();
             if (!f.depth_counts.empty()) {
               py::array_t<std::uint16_t> s({f.size, f.size});
               std::memcpy(s.mutable_data(), f.depth_counts.data(), f.depth_counts.size() * sizeof(std::uint16_t));
               counts = s;
             }
             return py::make_tuple(g, d, counts);
           }, py::arg("bin"), py::arg("size") = 0, py::arg("sensor") = false)
      .def_property_readonly("camera_kind", [](const Cell& c) { return std::string(to_string(c.config().camera.kind)); })
      .def("layers", [](const Cell& c, const py::object& bin, int size) {
             const int b = bin_arg(bin);
             std::vector<std::uint8_t> l;
             {
               py::gil_scoped_release release;
               l = c.layers(b, size);
             }
             const auto n = static_cast<py::ssize_t>(std::lround(std::sqrt(static_cast<double>(l.size()))));
             py::array_t<std::uint8_t> a({n, n});
             std::memcpy(a.mutable_data(), l.data(), l.size());
             return a;
           }, py::arg("bin"), py::arg("size") = 0)
      .def("place_calibration_target", [](Cell& c, const py::object& bin, double h) { c.place_calibration_target(bin_arg(bin), h); },
           py::arg("bin"), py::arg("height"))
      .def("hold_calibration_target", [](Cell& c, const py::object& bin, bool hold) { c.hold_calibration_target(bin_arg(bin), hold); },
           py::arg("bin"), py::arg("hold") = true)
      .def_property_readonly_static("calibration_target_mount", [](const py::object&) { return Cell::calibration_target_mount(); })
      .def("camera_fingerprint", [](const Cell& c, const py::object& bin) { return c.camera_fingerprint(bin_arg(bin)); }, py::arg("bin"))
      .def("calibration_points", [](const Cell& c, const py::object& bin) { return c.calibration_points(bin_arg(bin)); }, py::arg("bin"))
      .def("bin_floor_centre", [](const Cell& c, const py::object& bin) { return c.bin_floor_centre(bin_arg(bin)); }, py::arg("bin"))
      .def_property_readonly("bin_floor_size", &Cell::bin_floor_size)
      .def_property_readonly("bin_wall_height", &Cell::bin_wall_height)
      .def("site_centre", &Cell::site_centre, py::arg("site"))
      .def_property_readonly("shaft_width", &Cell::shaft_width)
      .def_property_readonly("seed", [](const Cell& c) { return c.config().seed; })
      .def_property_readonly("image_size", [](const Cell& c) { return c.config().camera.size; })
      .def_property_readonly("camera_field", [](const Cell& c) { return c.config().camera.field; })
      .def_property_readonly("max_opening", [](const Cell& c) { return c.config().hand.max_opening; })
      .def_property_readonly("hand", [](const Cell& c) { return c.hand_name(); })
      .def_property_readonly("grip_force_default", [](const Cell& c) { return c.config().limits.grip_force_default; });
}
