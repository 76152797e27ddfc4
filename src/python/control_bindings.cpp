// Bindings of the controller side: the message bus (LCM transport), the controller with its
// executive and trace, the two-plane camera model and the controller's configuration.
#include <cmath>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <deque>
#include <memory>
#include <regex>
#include <string>

#include "common.hpp"
#include "holdsite/control/calibration_file.hpp"
#include "holdsite/control/tool_chooser.hpp"
#include "holdsite/control/camera_model.hpp"
#include "holdsite/control/controller.hpp"
#include "holdsite/control/designed.hpp"
#include "holdsite/control/vision_task.hpp"
#include "holdsite/transport/transport.hpp"
#include "holdsite/units.hpp"

namespace py = pybind11;
using namespace holdsite;

namespace {

// A transport plus a recorder of every message it carries, so that Python can read all of it.
class PyBus {
 public:
  PyBus(const std::string& url, const std::string& record) : t_(make_lcm_transport(url)) {
    t_->subscribe_raw(".*", [this](const std::string& ch, const std::uint8_t* d, std::size_t n) {
      ++count_;
      last_channel_ = ch;
      if (!record_all_ && !std::regex_match(ch, record_)) return;
      log_.emplace_back(ch, std::string(reinterpret_cast<const char*>(d), n));
    });
    record_all_ = record == ".*";
    record_ = std::regex(record);
  }
  // Delivers one message at a time until one on `channel` (a regex) was delivered, at most
  // max_messages; waits at most timeout_ms for each. Returns the number delivered.
  long handle_until(const std::string& channel, long max_messages, int timeout_ms) {
    const std::regex want(channel);
    py::gil_scoped_release release;
    long n = 0;
    while (n < max_messages) {
      if (t_->handle_one(timeout_ms) == 0) break;
      ++n;
      if (std::regex_match(last_channel_, want)) break;
    }
    return n;
  }
  void publish(const std::string& channel, py::bytes data) {
    std::string s = data;
    t_->publish_raw(channel, s.data(), s.size());
  }
  int handle(int timeout_ms) {
    py::gil_scoped_release release;
    return t_->handle(timeout_ms);
  }
  int drain() {
    py::gil_scoped_release release;
    return t_->drain();
  }
  // Messages delivered since the last take(), as (channel, bytes), oldest first.
  py::list take() {
    py::list out;
    for (auto& [ch, d] : log_) out.append(py::make_tuple(ch, py::bytes(d)));
    log_.clear();
    return out;
  }
  std::uint64_t count() const { return count_; }
  Transport& transport() { return *t_; }
  const std::string& url() const { return t_->url(); }

 private:
  std::unique_ptr<Transport> t_;
  std::deque<std::pair<std::string, std::string>> log_;
  std::uint64_t count_ = 0;
  std::string last_channel_;
  bool record_all_ = true;
  std::regex record_;
};

py::dict stats_dict(const CycleStats& s) {
  py::dict d;
  d["images"] = s.images;
  d["image_cycles"] = s.image_cycles;
  d["attempts"] = s.attempts;
  d["removed_at"] = py::make_tuple(s.removed_at[0], s.removed_at[1], s.removed_at[2]);
  d["not_removed"] = s.not_removed;
  d["parts_removed"] = s.parts_removed;
  d["double_picks"] = s.double_picks;
  d["unreachable"] = s.unreachable;
  d["vision_overruns"] = s.overruns;
  d["calibrations"] = s.calibrations;
  d["timeouts"] = s.timeouts;
  d["outside_bin"] = s.outside_bin;
  d["arm_seconds"] = utime_to_seconds(s.arm_utime);
  d["start_seconds"] = utime_to_seconds(s.start_utime);
  d["end_seconds"] = utime_to_seconds(s.end_utime);
  d["bin_empty"] = py::make_tuple(s.bin_empty[0], s.bin_empty[1]);
  d["finished"] = s.finished;
  d["failure"] = s.failure;
  return d;
}

CalibrationTarget target_from(py::dict d) {
  CalibrationTarget t;
  for (auto item : d) {
    const std::string k = py::str(item.first);
    if (k == "nx") t.nx = item.second.cast<int>();
    else if (k == "ny") t.ny = item.second.cast<int>();
    else if (k == "pitch") t.pitch = item.second.cast<double>();
    else if (k == "center_x") t.center_x = item.second.cast<double>();
    else if (k == "center_y") t.center_y = item.second.cast<double>();
    else if (k == "missing_corner") t.missing_corner = item.second.cast<bool>();
    else if (k == "dark_dots") t.dark_dots = item.second.cast<bool>();
    else if (k == "prior_u") t.prior_u = item.second.cast<std::array<double, 2>>();
    else if (k == "prior_v") t.prior_v = item.second.cast<std::array<double, 2>>();
    else throw py::value_error("calibration target: unknown key '" + k + "'");
  }
  t.validate();
  return t;
}

std::vector<Correspondence> corr_from(const std::vector<std::array<double, 4>>& v) {
  std::vector<Correspondence> out;
  for (auto& a : v) out.push_back({a[0], a[1], a[2], a[3]});
  return out;
}

Gray8View gray_view(const py::array& a, const char* name) {
  py::array c = py_detail::checked_image(a, name);
  if (py_detail::is_u16(c)) throw py::value_error(std::string(name) + " must be uint8");
  return py_detail::view_of<std::uint8_t>(c);
}

}  // namespace

Transport& bus_transport(py::object bus) { return bus.cast<PyBus&>().transport(); }

void init_control(py::module_& m) {
  py::register_exception<TransportError>(m, "TransportError", PyExc_OSError);
  py::register_exception<CalibrationError>(m, "CalibrationError", PyExc_ValueError);

  py::class_<PyBus>(m, "Bus", R"doc(A message bus: LCM at `url` (memq:// in one process, udpm://... between
processes, file:///x.lcmlog?mode=w for a log), recording every message it delivers.)doc")
      .def(py::init<const std::string&, const std::string&>(), py::arg("url") = kDefaultLcmUrl, py::arg("record") = ".*",
           "record: regular expression of the channels whose messages take() returns.")
      .def("handle_until", &PyBus::handle_until, py::arg("channel") = ".*", py::arg("max_messages") = 1, py::arg("timeout_ms") = 0,
           "Delivers one message at a time until one on `channel` (regex) was delivered (at most max_messages).")
      .def("publish", &PyBus::publish, py::arg("channel"), py::arg("data"))
      .def("handle", &PyBus::handle, py::arg("timeout_ms") = 0, "Delivers queued messages; waits at most timeout_ms for the first.")
      .def("drain", &PyBus::drain, "Delivers until nothing is queued (memq: everything published so far, and what handlers publish).")
      .def("take", &PyBus::take, "Messages delivered since the last take(): list of (channel, bytes).")
      .def_property_readonly("count", &PyBus::count)
      .def_property_readonly("url", &PyBus::url);

  py::class_<CameraModel>(m, "CameraModel", "The two-plane camera model (see camera_model.hpp).")
      .def_static("fit", [](double zl, const std::vector<std::array<double, 4>>& low, double zh,
                            const std::vector<std::array<double, 4>>& high) { return CameraModel::fit(zl, corr_from(low), zh, corr_from(high)); },
                  py::arg("z_low"), py::arg("low"), py::arg("z_high"), py::arg("high"),
                  "Fits from correspondences [(u, v, x, y), ...] on each plane.")
      .def_static("calibrate", [](const py::array& lo, double zl, const py::array& hi, double zh, py::dict target) {
                    return CameraModel::calibrate(gray_view(lo, "image_low"), zl, gray_view(hi, "image_high"), zh, target_from(target));
                  }, py::arg("image_low"), py::arg("z_low"), py::arg("image_high"), py::arg("z_high"), py::arg("target"))
      .def_property_readonly("valid", &CameraModel::valid)
      .def_property_readonly("z_low", &CameraModel::z_low)
      .def_property_readonly("z_high", &CameraModel::z_high)
      .def("plane_point", &CameraModel::plane_point, py::arg("plane"), py::arg("u"), py::arg("v"))
      .def("line_of_sight", [](const CameraModel& c, double u, double v) {
             auto l = c.line_of_sight(u, v);
             return py::make_tuple(l.point, l.direction);
           }, py::arg("u"), py::arg("v"), "(point on the upper plane, unit direction down), robot frame")
      .def("point_at_z", &CameraModel::point_at_z, py::arg("u"), py::arg("v"), py::arg("z"))
      .def("wrist_angle", &CameraModel::wrist_angle, py::arg("u"), py::arg("v"), py::arg("angle_rad"), py::arg("z"))
      .def("rms_residual", &CameraModel::rms_residual, py::arg("plane"))
      .def("metres_per_pixel", &CameraModel::metres_per_pixel, py::arg("plane"), py::arg("u"), py::arg("v"))
      .def("to_text", &CameraModel::to_text, "The text form (CameraModel::save): load(to_text()) is this model exactly.")
      .def_static("from_text", &CameraModel::from_text, py::arg("text"), py::arg("source") = "camera model",
                  "Reads CameraModel::save's text; CalibrationError (ValueError) names the line.");

  m.def("read_calibration_file", [](const std::string& path) {
          const CalibrationFile f = CalibrationFile::read(path);
          py::dict out;
          out["date"] = f.date;
          py::list cams;
          for (const auto& c : f.camera) {
            py::dict d;
            d["image_size"] = py::make_tuple(c.width, c.height);
            d["pose_fingerprint"] = c.pose_fingerprint;
            d["residual_px"] = py::make_tuple(c.residual_px(0), c.residual_px(1));
            d["residual_mm"] = py::make_tuple(c.residual_mm(0), c.residual_mm(1));
            d["model"] = c.model;
            cams.append(d);
          }
          out["cameras"] = cams;
          return out;
        }, py::arg("path"), "A calibration file (calibration_file.hpp), checked; ConfigError (ValueError) names the file and what is wrong.");
  m.def("calibration_mismatch", [](const std::string& path, int bin, int width, int height, const std::string& fingerprint) {
          return CalibrationFile::read(path).mismatch(bin, width, height, fingerprint);
        }, py::arg("path"), py::arg("bin"), py::arg("width"), py::arg("height"), py::arg("pose_fingerprint"),
        "'' when the file's camera `bin` is this camera, else what differs.");
  m.attr("MAX_CALIBRATION_RESIDUAL_PX") = kMaxCalibrationResidualPx;

  m.def("find_dots", [](const py::array& img, bool dark) {
          std::vector<std::array<double, 3>> out;
          for (auto& d : find_dots(gray_view(img, "image"), dark)) out.push_back({d.u, d.v, static_cast<double>(d.area)});
          return out;
        }, py::arg("image"), py::arg("dark") = true, "Calibration dots: [(u, v, area), ...].");
  m.def("match_target", [](const std::vector<std::array<double, 2>>& uv, py::dict target) {
          std::vector<Dot> dots;
          for (auto& p : uv) dots.push_back({p[0], p[1], 1});
          std::vector<std::array<double, 4>> out;
          for (auto& c : match_target(dots, target_from(target))) out.push_back({c.u, c.v, c.x, c.y});
          return out;
        }, py::arg("dots"), py::arg("target"), "Dots [(u, v), ...] → correspondences [(u, v, x, y), ...].");

  m.attr("LAY_MIN_HEIGHT") = Cycle::kLayMinHeight;
  m.def("lay_down_path", [](const std::array<double, 3>& touch, double wrist, double release_z) {
          for (double v : {touch[0], touch[1], touch[2], wrist, release_z})
            if (!std::isfinite(v)) throw py::value_error("lay_down_path: touch, wrist and release_z must be finite");
          return Cycle::lay_down_path(touch, wrist, release_z);
        }, py::arg("touch"), py::arg("wrist"), py::arg("release_z"),
        "The controller's lay-down (Cycle::lay_down_path): from `touch` (m, where the hanging part met the site) "
        "and the wrist (rad), the two moves' targets: back across the closing direction at the touch's height, "
        "then down to release_z. It starts when the touch is LAY_MIN_HEIGHT or more above release_z.");
  m.def("make_holdsite", [](int x, int y, double angle_deg, double magnitude, int rank) {
          Holdsite h;
          h.x = x, h.y = y, h.cx = x, h.cy = y, h.angle_deg = angle_deg, h.magnitude = magnitude, h.rank = rank;
          return h;
        }, py::arg("x"), py::arg("y"), py::arg("angle_deg"), py::arg("magnitude"), py::arg("rank"),
        "A Holdsite from a holdsite_t message's fields (for overlays).");
  m.def("describe_controller_config", &describe_controller_config);
  m.def("calibration_file_of", [](const std::string& text, const std::string& source) {
          return parse_controller_config(text, source).calibration.file;
        }, py::arg("text"), py::arg("source") = "config", "The configuration's [calibration] file (\"\": none).");
  m.def("section_half_rows", &section_half_rows, py::arg("length_mm"), py::arg("m_per_px"),
        "[rescore] section_length as the rows either way of a candidate's centre the section check reads at m_per_px "
        "(designed.hpp; 0: off).");
  m.def("hand_of", [](const std::string& text, const std::string& source) {
          return parse_controller_config(text, source).arm.hand;
        }, py::arg("text"), py::arg("source") = "config", "The configuration's [arm] hand (the cell must have the same).");
  m.def("choose_tool", [](const std::string& text, std::array<int, 2> attempts, std::array<int, 2> successes, int mounted,
                          std::array<bool, 2> has_site) {
          std::array<ToolTally, 2> tally{};
          for (std::size_t t = 0; t < 2; ++t) {
            if (attempts[t] < 0 || successes[t] < 0 || successes[t] > attempts[t])
              throw ConfigError("choose_tool: tool " + std::to_string(t) + " has " + std::to_string(successes[t]) + " successes in " +
                                std::to_string(attempts[t]) + " attempts");
            tally[t] = {attempts[t], successes[t]};
          }
          if (mounted != 0 && mounted != 1) throw ConfigError("choose_tool: mounted must be 0 (the jaws) or 1 (the cup)");
          const ToolChoice c = choose_tool(parse_controller_config(text, "config").tools, tally, mounted, has_site);
          py::dict d;
          d["tool"] = c.tool;
          d["rate"] = py::make_tuple(c.rate[0], c.rate[1]);
          d["value"] = py::make_tuple(c.value[0], c.value[1]);
          return d;
        }, py::arg("config"), py::arg("attempts"), py::arg("successes"), py::arg("mounted"), py::arg("has_site"),
        "The tool changer's choice ([arm] hand = \"both\"; tool_chooser.hpp) under the configuration's [tools]: "
        "{tool: 0 jaws / 1 cup / -1 none, rate: (each tool's posterior mean), value: (its expected parts per second)}.");
  m.def("jaws_hold_any", [](const std::string& text) { return jaws_hold_any(parse_controller_config(text, "config")); },
        py::arg("config"),
        "Whether the configuration's jaws ([arm] open_width) close on any of its [rescore] parts (tool_chooser.hpp): with "
        "both tools, a bin of only wider parts gets no jaw attempt.");
  m.def("config_value", [](const std::string& text, const std::string& table, const std::string& name) {
          const py::object loads = py::module_::import("tomllib").attr("loads");
          const py::dict parsed = loads("v = " + config_key_value(parse_controller_config(text, "config"), table, name));
          return py::object(parsed["v"]);  // an owned value, not an accessor into the temporary
        }, py::arg("config"), py::arg("table"), py::arg("name"),
        "The value [table] name resolves to in the configuration text (the hand's defaults, then the file's keys); "
        "raises ConfigError (ValueError) for a bad configuration or an unknown key.");
  m.def("check_controller_config", [](const std::string& text, const std::string& source) {
          parse_controller_config(text, source);
        }, py::arg("text"), py::arg("source") = "config", "Raises ConfigError (ValueError) naming the bad key.");
  m.def("lsi2_reference_ops", [](const DetectorConfig& c) { return lsi2_reference_ops(c); }, py::arg("config"));
  m.def("reference_frame", [](int w, int h, std::uint32_t seed) {
          auto f = reference_frame(w, h, seed);
          py::array_t<std::uint8_t> a({h, w});
          std::copy(f.begin(), f.end(), a.mutable_data());
          return a;
        }, py::arg("width") = 128, py::arg("height") = 128, py::arg("seed") = 1);
  m.def("config_keys", [] {
          const py::object loads = py::module_::import("tomllib").attr("loads");
          py::list out;
          for (const auto& k : controller_config_keys()) {
            py::dict d;
            d["table"] = k.table;
            d["name"] = k.name;
            d["type"] = to_string(k.type);
            d["default"] = loads("v = " + k.default_toml)["v"];
            d["default_toml"] = k.default_toml;
            d["doc"] = k.doc;
            d["field"] = k.field;
            d["range"] = k.range;
            const bool vec = k.type == ConfigType::Vec2 || k.type == ConfigType::Vec3;
            d["min"] = k.min.empty() ? py::object(py::none()) : vec ? py::object(py::cast(k.min)) : py::object(py::float_(k.min[0]));
            d["max"] = k.max.empty() ? py::object(py::none()) : vec ? py::object(py::cast(k.max)) : py::object(py::float_(k.max[0]));
            d["min_open"] = k.min_open;
            d["max_open"] = k.max_open;
            d["choices"] = k.choices.empty() ? py::object(py::none()) : py::object(py::cast(k.choices));
            out.append(d);
          }
          return out;
        }, R"doc(The controller's configuration keys, from the one key table (src/control/config.cpp), in the order of
describe_controller_config(): [{table, name, type ('int', 'float', 'bool', 'str', 'vec2', 'vec3'), default (the
value), default_toml (as TOML), doc, field (the C++ member it sets), range (the documented range, as the docs write
it), min, max (numbers: the limits, a list per component for arrays; else None), min_open, max_open (an end
excluded), choices (strings with a fixed set of values: the list; else None)}, ...].)doc");
  m.def("cpu_ns_per_op", [](const std::string& text) {
          auto c = parse_controller_config(text);
          return cpu_ns_per_op(c.cpu, c.detector);
        }, py::arg("config_text") = "");

  py::class_<Controller>(m, "Controller", R"doc(The controller (executive, vision task, dual-bin cycle) on a Bus.
config_text: the cell.toml text ("" for every default). It acts on each TICK the bus delivers.)doc")
      .def(py::init([](PyBus& bus, const std::string& text, const std::string& source, std::size_t cap) {
             return std::make_unique<Controller>(parse_controller_config(text, source), bus.transport(), cap);
           }), py::arg("bus"), py::arg("config_text") = "", py::arg("source") = "config",
           py::arg("trace_capacity") = std::size_t{1} << 20, py::keep_alive<1, 2>())
      .def_property_readonly("finished", &Controller::finished)
      .def_property_readonly("now_us", &Controller::now)
      .def_property_readonly("grants", &Controller::grants)
      .def_property_readonly("error", &Controller::error)
      .def_property_readonly("vision_seconds", &Controller::vision_seconds)
      .def_property_readonly("max_arm_wait_us", [](const Controller& c) { return c.executive().max_arm_wait_utime(); })
      .def_property_readonly("max_slice_us", [](const Controller& c) { return c.vision().max_slice_utime(); })
      .def_property_readonly("ns_per_op", [](const Controller& c) { return c.vision().ns_per_op(); })
      .def_property_readonly("detector_config", [](const Controller& c) { return c.vision().detector().config(); },
                             "the vision task's detector configuration (S = rescore.candidates while rescoring)")
      .def_property_readonly("rescore_shape", [](const Controller& c) {
        const auto& rs = c.vision().rescorers(0);
        return rs.empty() ? py::make_tuple(0, 0) : py::make_tuple(rs[0].rows(), rs[0].cols());
      }, "(rows, cols) of bin A's first rescoring template; (0, 0) when none is installed")
      .def("rescore_filters", [](const Controller& c, int bin) {
        if (bin < 0 || bin > 1) throw py::value_error("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
        py::list out;
        const auto& rs = c.vision().rescorers(bin);
        for (std::size_t k = 0; k < rs.size(); ++k)
          out.append(py::make_tuple(c.vision().rescorer_info(bin)[k].part, c.vision().rescorer_info(bin)[k].m_per_px,
                                    rs[k].rows(), rs[k].cols()));
        return out;
      }, py::arg("bin"), "[(part, m_per_px, rows, cols), ...]: the filters bin's candidates are scored by (empty: none "
         "installed; m_per_px 0 for a filter file's)")
      .def("footprint", [](const Controller& c, int bin) {
        if (bin < 0 || bin > 1) throw py::value_error("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
        const FingerFootprint& f = c.vision().footprint(bin);
        py::dict d;
        d["inner"] = f.inner, d["thickness"] = f.thickness, d["width"] = f.width, d["insertion"] = f.insertion, d["falloff"] = f.falloff;
        return d;
      }, py::arg("bin"), "bin's finger footprints for the clearance ranking (pixels; insertion and falloff in mm; "
         "thickness 0: the check is off)")
      .def_property_readonly("trace_dropped", [](const Controller& c) { return c.trace().dropped(); })
      .def_property_readonly("ignored_messages", &Controller::ignored_messages)
      .def_property_readonly("bad_frames", &Controller::bad_frames)
      .def_property_readonly("retransmits", &Controller::retransmits)
      .def_property_readonly("cell_outages", &Controller::cell_outages)
      .def_property_readonly("cell_lost", &Controller::cell_lost)
      .def_property_readonly("notices", &Controller::notices, "Every line the controller said about a fault, oldest first.")
      .def("stats", [](const Controller& c) { return stats_dict(c.stats()); })
      .def("trace", [](const Controller& c, std::size_t start) {
             py::list out;
             const auto& ev = c.trace().events();
             for (std::size_t i = start; i < ev.size(); ++i)
               out.append(py::make_tuple(ev[i].utime, to_string(ev[i].task), to_string(ev[i].kind), static_cast<int>(ev[i].bin), ev[i].value));
             return out;
           }, py::arg("start") = 0, "Events [(utime_us, task, event, bin, value), ...] from index start.")
      .def("trace_size", [](const Controller& c) { return c.trace().events().size(); })
      .def("camera", [](Controller& c, int bin) { return c.cycle().camera(bin); }, py::arg("bin"))
      .def("set_camera", [](Controller& c, int bin, const CameraModel& m) {
             const std::string e = c.cycle().set_camera(bin, m);
             if (!e.empty()) throw py::value_error(e);
           }, py::arg("bin"), py::arg("model"),
           "Replaces a bin's camera model after calibration (tests: a wrong model must make grasps fail); with "
           "[rescore] filter = \"designed\" the bin's filters are designed again at its scale.")
      .def("view_box", [](Controller& c, int bin) { return c.cycle().view_box(bin); }, py::arg("bin"))

      .def("calibration_text", &Controller::calibration_text,
           "The calibration file of both cameras' models (holdsite calibrate); CalibrationError before both are calibrated.")
      .def("camera_fingerprint", &Controller::camera_fingerprint, py::arg("bin"))
      .def("use_calibration", [](Controller& c, const std::string& text, const std::string& source) {
             c.use_calibration(CalibrationFile::from_text(text, source), source);
           }, py::arg("text"), py::arg("source") = "calibration",
           "Both cameras' models from a calibration file's text, before the session starts (ConfigError if it does not fit).")
      .def("set_checkpoint", &Controller::set_checkpoint, py::arg("path"),
           "Writes a checkpoint to path at every safe point of the cycle (holdsited --checkpoint).")
      .def("write_checkpoint", &Controller::write_checkpoint, py::arg("path"))
      .def("resume_from", &Controller::resume_from, py::arg("path"),
           "Continues the session checkpointed in path (holdsited --resume); ConfigError (ValueError) if it cannot.")
      .def_property_readonly("awaiting_external", &Controller::awaiting_external,
                             "An external vision node's answer is awaited ([vision] source = \"external\"): the cell's clock is held.")
      .def("poll_external", &Controller::poll_external,
           "Skips frames whose external answer is overdue ([vision] external_budget_seconds) and acts on a held TICK.")
      .def("external_stats", [](const Controller& c) -> py::object {
             const ExternalVision* e = c.external();
             if (e == nullptr) return py::none();
             py::dict d;
             d["answers"] = e->answers();
             d["skipped"] = e->skipped();
             d["dropped_sites"] = e->dropped_sites();
             d["node"] = e->node_name();
             d["budget_seconds"] = e->config().budget_seconds;
             return d;
           }, "External vision's counters ({answers, skipped, dropped_sites, node, budget_seconds}); None with the internal source.")
      .def_property_readonly("checkpoints_written", &Controller::checkpoints_written)
      .def_property_readonly("resumes", &Controller::resumes)
      .def("surface_z", [](Controller& c, int bin, double x, double y) { return c.cycle().surface_z(bin, x, y); },
           py::arg("bin"), py::arg("x"), py::arg("y"), "The reach model's bin surface under (x, y), m (cycle.hpp).")
      .def("lowest_tcp_z", [](Controller& c, int bin, double x, double y, double wrist) { return c.cycle().lowest_tcp_z(bin, x, y, wrist); },
           py::arg("bin"), py::arg("x"), py::arg("y"), py::arg("wrist"),
           "The lowest tool point at (x, y) with the open hand clear of the bin's floor and walls, m (cycle.hpp).")
      .def("reach", [](Controller& c, int bin, double u, double v, double angle_deg, double magnitude) {
             Holdsite h;
             h.x = static_cast<int>(std::lround(u)), h.y = static_cast<int>(std::lround(v)), h.cx = u, h.cy = v, h.angle_deg = angle_deg;
             h.magnitude = magnitude;
             py::dict d;
             d["reachable"] = c.cycle().reachable(bin, h);
             d["lowest"] = c.cycle().lowest_point(bin, h);
             d["on_seam"] = c.cycle().on_seam(bin, h);
             return d;
           }, py::arg("bin"), py::arg("u"), py::arg("v"), py::arg("angle_deg"), py::arg("magnitude") = 0.0,
           "Whether a holdsite at pixel (u, v), image angle and magnitude M is reachable, its lowest point, and whether it lies on "
           "the seam at a wall's foot (needs a calibrated camera).");
}
