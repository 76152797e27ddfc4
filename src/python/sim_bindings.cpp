// holdsite._core.SimCell: the simulated cell. python/holdsite/sim.py wraps it as holdsite.sim.Cell
// (bin names, part dicts); every long call releases the GIL.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstring>
#include <map>
#include <string>

#include "holdsite/error.hpp"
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
      {"physics.dt", &c.physics.dt}, {"physics.mu_steel", &c.physics.mu_steel}, {"physics.mu_titanium", &c.physics.mu_titanium},
      {"physics.rolling_resistance", &c.physics.rolling_resistance},
      {"physics.erp", &c.physics.erp}, {"physics.cfm", &c.physics.cfm}, {"physics.settle_speed", &c.physics.settle_speed},
      {"physics.settle_spin", &c.physics.settle_spin}, {"physics.settle_hold", &c.physics.settle_hold},
      {"physics.settle_timeout", &c.physics.settle_timeout}, {"physics.penetration_limit", &c.physics.penetration_limit},
      {"hand.max_opening", &c.hand.max_opening}, {"hand.finger_thickness", &c.hand.finger_thickness},
      {"hand.finger_width", &c.hand.finger_width}, {"hand.finger_length", &c.hand.finger_length},
      {"hand.proximity_range", &c.hand.proximity_range}, {"hand.grasp_beam_height", &c.hand.grasp_beam_height},
      {"hand.finger_mu", &c.hand.finger_mu},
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

CellConfig make_config(std::uint64_t seed, int image_size, const py::dict& params) {
  CellConfig c;
  c.seed = seed;
  c.camera.size = image_size;
  auto f = fields(c);
  for (auto item : params) {
    const std::string key = py::str(item.first);
    if (key == "mark_a.on" || key == "mark_b.on") {
      c.marks[key[5] == 'a' ? 0 : 1].on = item.second.cast<bool>();
      continue;
    }
    if (key == "site.conveyor") {
      c.site_conveyor = item.second.cast<bool>();
      continue;
    }
    if (key == "physics.iterations") {
      c.physics.iterations = item.second.cast<int>();
      continue;
    }
    auto it = f.find(key);
    if (it == f.end()) {
      std::string known;
      for (const auto& kv : f) known += (known.empty() ? "" : ", ") + kv.first;
      throw ConfigError("unknown cell parameter '" + key + "'; known: physics.iterations, site.conveyor, mark_a.on, mark_b.on, " + known);
    }
    const double v = item.second.cast<double>();
    if (!std::isfinite(v)) throw ConfigError("cell parameter '" + key + "' must be finite");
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
    return d;
  }, "Every tunable number of the simulated cell and its default (SI units).");
  m.def("sim_part_types", [] { return part_type_names(); });

  py::class_<Cell>(m, "SimCell")
      .def(py::init([](std::uint64_t seed, int image_size, const py::dict& params) {
             CellConfig c = make_config(seed, image_size, params);
             py::gil_scoped_release release;
             return std::make_unique<Cell>(c);
           }),
           py::arg("seed") = 0, py::arg("image_size") = 128, py::arg("params") = py::dict())
      .def("load", [](Cell& c, const py::object& bin, const std::vector<std::pair<std::string, int>>& parts) {
             const int b = bin_arg(bin);
             std::vector<PartCount> req;
             for (const auto& [name, n] : parts) req.push_back({part_type_from_string(name), n});
             LoadReport r;
             {
               py::gil_scoped_release release;
               r = c.load(b, req);
             }
             py::dict d;
             d["bin"] = b == 0 ? "A" : "B";
             d["dropped"] = r.dropped, d["settled"] = r.settled, d["settle_time"] = r.settle_time;
             d["wall_seconds"] = r.wall_seconds, d["max_penetration"] = r.max_penetration;
             return d;
           }, py::arg("bin"), py::arg("parts"))
      .def("freeze", [](Cell& c, const py::object& bin) { c.freeze(bin_arg(bin)); }, py::arg("bin"))
      .def("step", &Cell::step, Gil())
      .def("advance", &Cell::advance, py::arg("seconds"), Gil())
      .def("wait", &Cell::wait, py::arg("timeout"), Gil())
      .def_property_readonly("time", &Cell::time)
      .def("move_to", &Cell::move_to, py::arg("x"), py::arg("y"), py::arg("z"), py::arg("wrist") = 0.0)
      .def("guarded_move", &Cell::guarded_move, py::arg("direction"), py::arg("max_travel"), py::arg("speed"))
      .def("guarded_move_down", &Cell::guarded_move_down, py::arg("max_travel"), py::arg("speed"))
      .def("open", &Cell::open, py::arg("gap"))
      .def("close", &Cell::close, py::arg("force"))
      .def("stop", &Cell::stop)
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
      .def("render", [](Cell& c, const py::object& bin, int size) {
             const int b = bin_arg(bin);
             Frame f;
             {
               py::gil_scoped_release release;
               f = c.render(b, size);
             }
             py::array_t<std::uint8_t> g({f.size, f.size});
             std::memcpy(g.mutable_data(), f.gray.data(), f.gray.size());
             py::array_t<float> d({f.size, f.size});
             std::memcpy(d.mutable_data(), f.depth.data(), f.depth.size() * sizeof(float));
             return py::make_tuple(g, d);
           }, py::arg("bin"), py::arg("size") = 0)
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
      .def("calibration_points", [](const Cell& c, const py::object& bin) { return c.calibration_points(bin_arg(bin)); }, py::arg("bin"))
      .def("bin_floor_centre", [](const Cell& c, const py::object& bin) { return c.bin_floor_centre(bin_arg(bin)); }, py::arg("bin"))
      .def_property_readonly("bin_floor_size", &Cell::bin_floor_size)
      .def_property_readonly("bin_wall_height", &Cell::bin_wall_height)
      .def("site_centre", &Cell::site_centre, py::arg("site"))
      .def_property_readonly("shaft_width", &Cell::shaft_width)
      .def_property_readonly("seed", [](const Cell& c) { return c.config().seed; })
      .def_property_readonly("image_size", [](const Cell& c) { return c.config().camera.size; })
      .def_property_readonly("max_opening", [](const Cell& c) { return c.config().hand.max_opening; })
      .def_property_readonly("grip_force_default", [](const Cell& c) { return c.config().limits.grip_force_default; });
}
