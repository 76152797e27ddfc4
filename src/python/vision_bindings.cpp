#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <climits>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <string>

#include "common.hpp"
#include "holdsite/control/controller_config.hpp"
#include "holdsite/vision/depth.hpp"
#include "holdsite/vision/graspability.hpp"
#include "holdsite/vision/cup_filter.hpp"
#include "holdsite/vision/detector.hpp"
#include "holdsite/vision/proposer.hpp"
#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

namespace py = pybind11;
using namespace holdsite;
using py_detail::checked_image;
using py_detail::is_u16;
using py_detail::view_of;

namespace {

// The [detector] keys of the key table (src/control/config.cpp) that configure a DetectorConfig
// (the table's other [detector] key, method, is the controller's choice of proposer).
const std::vector<ConfigKeyInfo>& detector_keys() {
  static const std::vector<ConfigKeyInfo> keys = [] {
    std::vector<ConfigKeyInfo> out;
    for (auto& k : controller_config_keys())
      if (k.table == "detector" && k.field.rfind("detector.", 0) == 0) out.push_back(k);
    return out;
  }();
  return keys;
}

// A Python value for `key` as the table's setter takes it; a value of the wrong type is a
// TypeError naming the key, like any other wrongly typed argument.
ConfigValue config_value(const ConfigKeyInfo& key, const py::handle& o) {
  ConfigValue v;
  v.type = key.type == ConfigType::Int ? ConfigType::Double : key.type;
  const auto wrong = [&] {
    return py::type_error("DetectorConfig: " + key.name + " must be " + to_string(key.type) + ", got " +
                          std::string(py::repr(o)));
  };
  const bool is_bool = PyBool_Check(o.ptr());
  switch (key.type) {
    case ConfigType::Int: {
      if (is_bool || !PyIndex_Check(o.ptr())) throw wrong();
      const long long n = py::int_(py::reinterpret_borrow<py::object>(o)).cast<long long>();
      if (n < INT_MIN || n > INT_MAX) throw wrong();
      v.num = static_cast<double>(n);
      v.is_int = true;
      break;
    }
    case ConfigType::Double:
      if (is_bool || py::isinstance<py::str>(o)) throw wrong();
      try {
        v.num = py::float_(py::reinterpret_borrow<py::object>(o)).cast<double>();
      } catch (const py::error_already_set&) {
        throw wrong();
      }
      break;
    case ConfigType::Bool:
      if (!is_bool) throw wrong();
      v.boolean = o.cast<bool>();
      break;
    case ConfigType::String:
      if (!py::isinstance<py::str>(o)) throw wrong();
      v.str = o.cast<std::string>();
      break;
    case ConfigType::Vec2:
    case ConfigType::Vec3: throw wrong();  // no [detector] key is an array
  }
  return v;
}

// DetectorConfig(**keys): every key the table's, set by the table's own setters (the same parsing
// and checks as cell.toml's [detector]); the rest stays DetectorConfig's default.
DetectorConfig make_config(const py::args& args, const py::kwargs& kwargs) {
  if (!args.empty()) throw py::type_error("DetectorConfig() takes keyword arguments only, got " + std::to_string(args.size()) + " positional");
  ControllerConfig c;
  for (auto item : kwargs) {
    const std::string name = py::str(item.first);
    const ConfigKeyInfo* key = nullptr;
    for (const auto& k : detector_keys())
      if (k.name == name) key = &k;
    if (!key) {
      std::string names;
      for (const auto& k : detector_keys()) names += (names.empty() ? "" : ", ") + k.name;
      throw py::type_error("DetectorConfig() got an unexpected keyword argument '" + name + "' (keys: " + names + ")");
    }
    set_config_key(c, "detector", name, config_value(*key, item.second));
  }
  c.detector.validate();
  return c.detector;
}

// The class docstring, from the key table.
const std::string& detector_config_doc() {
  static const std::string doc = [] {
    std::string d = "Configuration of the PJ holdsite detector: the [detector] keys of cell.toml (the key table, "
                    "_core.config_keys()), as keyword arguments; each defaults to the value shown.\n\n";
    for (const auto& k : detector_keys()) d += k.name + " (" + to_string(k.type) + ", " + k.default_toml + "): " + k.doc + "\n";
    return d;
  }();
  return doc;
}

// A detector bound to one image shape and dtype, reusable without allocation.
class PyDetector {
 public:
  PyDetector(const DetectorConfig& config, int height, int width, bool depth16)
      : depth16_(depth16), det_(config, width, height, depth16 ? 65535u : 255u) {}

  py::list detect(const py::handle& obj, const py::handle& memory) {
    py::array a = checked_image(obj);
    check_shape(a);
    return run_detect(a, memory_of(memory));
  }

  // holdsite.detect's fast path: the holdsites when `obj` is an array this detector was configured
  // for, else None (the caller then finds or configures the right one), so that the module-level
  // call needs no Python reads of the shape and the dtype (about 0.15 µs).
  py::object detect_if_matching(const py::handle& obj, const py::handle& memory) {
    if (!py::isinstance<py::array>(obj)) return py::none();
    const auto a = py::reinterpret_borrow<py::array>(obj);
    if (!configured_for(a)) return py::none();
    if (!(a.flags() & py::array::c_style)) checked_image(obj);  // raises its named error
    return run_detect(a, memory_of(memory));
  }

  // detect() timed inside C++ (steady clock around each call, no Python in between), µs per call:
  // the reference beside which bench/bench_vision.py puts the Python call.
  std::vector<double> timings(const py::handle& obj, int reps) {
    if (reps < 1) throw py::value_error("reps must be >= 1, got " + std::to_string(reps));
    py::array a = checked_image(obj);
    check_shape(a);
    std::vector<double> out(static_cast<std::size_t>(reps));
    py::gil_scoped_release release;
    for (double& t : out) {
      const auto start = std::chrono::steady_clock::now();
      if (is_u16(a))
        det_.detect(view_of<std::uint16_t>(a), nullptr);
      else
        det_.detect(view_of<std::uint8_t>(a), nullptr);
      t = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count();
    }
    return out;
  }

  Holdsite measure(const py::handle& obj, int x, int y) {
    py::array a = checked_image(obj);
    check_shape(a);
    const int m = det_.config().window.margin();
    if (x < m || y < m || x >= det_.filter().image_width() - m || y >= det_.filter().image_height() - m)
      throw py::value_error("measure: (x, y) = (" + std::to_string(x) + ", " + std::to_string(y) +
                            ") is closer than the window margin " + std::to_string(m) + " to the image edge");
    // The 0°/90° responses come from the integral image, so integrate this image first.
    if (is_u16(a)) {
      det_.detect(view_of<std::uint16_t>(a), nullptr);
      return det_.measure(view_of<std::uint16_t>(a), x, y);
    }
    det_.detect(view_of<std::uint8_t>(a), nullptr);
    return det_.measure(view_of<std::uint8_t>(a), x, y);
  }

  // Zero-copy views of the detector's clipped numerator images; they keep the detector alive.
  py::array grid_view(const std::int32_t* data, py::handle self) const {
    const Grid& g = det_.grid();
    return py::array_t<std::int32_t>({g.height, g.width}, {static_cast<py::ssize_t>(g.width * 4), static_cast<py::ssize_t>(4)},
                                     data, self);
  }

  const Detector& det() const { return det_; }
  Detector& det() { return det_; }

 private:
  py::list run_detect(const py::array& a, FailureMemory* memory) {
    int n;
    const auto run = [&] {
      return is_u16(a) ? det_.detect(view_of<std::uint16_t>(a), memory) : det_.detect(view_of<std::uint8_t>(a), memory);
    };
    // Other Python threads may run while a large image is analysed; below 256² the analysis takes
    // about as long as handing the interpreter lock over and back, so it is kept.
    if (a.size() >= 256 * 256) {
      py::gil_scoped_release release;
      n = run();
    } else {
      n = run();
    }
    if (n < 0) throw py::value_error(std::string("image: ") + det_.error());
    py::list out(n);
    for (int i = 0; i < n; ++i) PyList_SET_ITEM(out.ptr(), i, py::cast(det_.holdsite(i)).release().ptr());
    return out;
  }


  // The optional failure memory: None, or a FailureMemory (named in the error otherwise).
  static FailureMemory* memory_of(const py::handle& memory) {
    if (memory.is_none()) return nullptr;
    if (!py::isinstance<FailureMemory>(memory))
      throw py::type_error("memory must be a holdsite.FailureMemory or None, got " +
                           std::string(py::str(py::type::of(memory).attr("__name__"))));
    return memory.cast<FailureMemory*>();
  }

  // The shape and dtype this detector was configured for.
  bool configured_for(const py::array& a) const {
    return a.ndim() == 2 && a.shape(0) == det_.filter().image_height() && a.shape(1) == det_.filter().image_width() &&
           a.dtype().is(depth16_ ? py::dtype::of<std::uint16_t>() : py::dtype::of<std::uint8_t>());
  }

  void check_shape(const py::array& a) const {
    if (!configured_for(a))
      throw py::value_error("image: expected " + std::string(depth16_ ? "uint16" : "uint8") + " of shape (" +
                            std::to_string(det_.filter().image_height()) + ", " + std::to_string(det_.filter().image_width()) +
                            ") as this Detector was configured, got " + py_detail::describe(a));
  }
  bool depth16_;
  Detector det_;
};

py::array_t<float> pj_response(const py::handle& obj, int W, int Lm, int Lp, double angle_deg, bool clip) {
  py::array a = checked_image(obj);
  const PJWindow win{W, Lm, Lp};
  win.validate();
  if (!std::isfinite(angle_deg)) throw py::value_error("angle_deg must be finite");
  const int h = static_cast<int>(a.shape(0)), w = static_cast<int>(a.shape(1));
  py::array_t<float> out({h, w});
  float* o = out.mutable_data();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i = 0; i < h * w; ++i) o[i] = nan;
  const double scale = win.scale();
  const double frac = std::fmod(std::fmod(angle_deg, 180.0) + 180.0, 180.0);
  const bool axis = frac == 0.0 || frac == 90.0;
  const bool u16 = is_u16(a);
  {
    py::gil_scoped_release release;
    if (axis) {
      // Running sums over the whole image at stride 1; only the requested orientation is kept,
      // over the region where that orientation's window fits.
      const bool zero = frac == 0.0;
      const int mx = zero ? win.half_length() : win.half_width();
      const int my = zero ? win.half_width() : win.half_length();
      if (w < 2 * mx + 1 || h < 2 * my + 1)
        throw ConfigError("image of " + std::to_string(w) + "x" + std::to_string(h) + " pixels is smaller than the window");
      // A 64-bit integral image of its own keeps the non-square margin exact for any input.
      std::vector<std::uint64_t> I(static_cast<std::size_t>(w + 1) * (h + 1), 0);
      for (int y = 0; y < h; ++y) {
        std::uint64_t run = 0;
        for (int x = 0; x < w; ++x) {
          run += u16 ? static_cast<const std::uint16_t*>(a.data())[y * w + x] : static_cast<const std::uint8_t*>(a.data())[y * w + x];
          I[(y + 1) * (w + 1) + x + 1] = I[y * (w + 1) + x + 1] + run;
        }
      }
      const auto box = [&](int x0, int y0, int x1, int y1) {
        return static_cast<std::int64_t>(I[y1 * (w + 1) + x1] - I[y0 * (w + 1) + x1] - I[y1 * (w + 1) + x0] + I[y0 * (w + 1) + x0]);
      };
      const int hl = win.half_length(), hw = win.half_width(), hp = win.half_plus();
      for (int y = my; y < h - my; ++y)
        for (int x = mx; x < w - mx; ++x) {
          std::int64_t outer, plus;
          if (zero) {
            outer = box(x - hl, y - hw, x + hl + 1, y + hw + 1);
            plus = box(x - hp, y - hw, x + hp + 1, y + hw + 1);
          } else {
            outer = box(x - hw, y - hl, x + hw + 1, y + hl + 1);
            plus = box(x - hw, y - hp, x + hw + 1, y + hp + 1);
          }
          double v = static_cast<double>(2LL * Lm * plus - static_cast<std::int64_t>(Lp) * (outer - plus)) * scale;
          if (clip && v < 0.0) v = 0.0;
          o[y * w + x] = static_cast<float>(v);
        }
    } else {
      // Direct rotated summation with bilinear reads, where the rotated window fits without clamping.
      const RotatedPJ rot(win, angle_deg);
      const double t = deg_to_rad(angle_deg);
      const double c = std::abs(std::cos(t)), s = std::abs(std::sin(t));
      const int reach = static_cast<int>(std::ceil(win.half_length() * c + win.half_width() * s)) + 1;
      const int reach_y = static_cast<int>(std::ceil(win.half_length() * s + win.half_width() * c)) + 1;
      for (int y = reach_y; y < h - reach_y; ++y)
        for (int x = reach; x < w - reach; ++x) {
          const std::int64_t q = u16 ? rot.numerator_q16(view_of<std::uint16_t>(a), x, y) : rot.numerator_q16(view_of<std::uint8_t>(a), x, y);
          double v = static_cast<double>(q) / 65536.0 * scale;
          if (clip && v < 0.0) v = 0.0;
          o[y * w + x] = static_cast<float>(v);
        }
    }
  }
  return out;
}

}  // namespace

void init_vision(py::module_& m) {
  py_detail::init_holdsite_type(m);
  py::class_<DetectorConfig>(m, "DetectorConfig", detector_config_doc().c_str())
      .def(py::init(&make_config))
      .def_property_readonly("W", [](const DetectorConfig& c) { return c.window.W; })
      .def_property_readonly("Lm", [](const DetectorConfig& c) { return c.window.Lm; })
      .def_property_readonly("Lp", [](const DetectorConfig& c) { return c.window.Lp; })
      .def_readonly("S", &DetectorConfig::S)
      .def_readonly("T", &DetectorConfig::T)
      .def_readonly("D", &DetectorConfig::D)
      .def_readonly("stride", &DetectorConfig::stride)
      .def_property_readonly("angle_method", [](const DetectorConfig& c) { return std::string(to_string(c.angle_method)); })
      .def_property_readonly("rank", [](const DetectorConfig& c) { return std::string(to_string(c.rank)); })
      .def_readonly("candidates", &DetectorConfig::candidates)
      .def_readonly("depth_mm_per_count", &DetectorConfig::depth_mm_per_count, "16-bit depth input: mm per count")
      .def_readonly("footprint_check", &DetectorConfig::footprint_check, "the finger footprints' check (Detector.set_footprint)")
      .def_readonly("footprint_margin", &DetectorConfig::footprint_margin, "the footprints clear this far below the fingertips' depth, mm")
      .def_property_readonly("cup_lip", [](const DetectorConfig& c) { return c.cup.window.lip; })
      .def_property_readonly("cup_max_spread", [](const DetectorConfig& c) { return c.cup.window.max_spread; })
      .def_property_readonly("cup_max_var", [](const DetectorConfig& c) { return c.cup.window.max_var; })
      .def_property_readonly("cup_T", [](const DetectorConfig& c) { return c.cup.T; })
      .def_property_readonly("cup_part_length", [](const DetectorConfig& c) { return c.cup.part_length; })
      .def_property_readonly("cup_max_slope", [](const DetectorConfig& c) { return c.cup.max_slope; })
      .def_property_readonly("cup_face_T", [](const DetectorConfig& c) { return c.cup.face_T; })
      .def_property_readonly("margin", [](const DetectorConfig& c) { return c.window.margin(); })
      .def_property_readonly("response_scale", [](const DetectorConfig& c) { return c.window.scale(); },
                             "Gray levels per numerator unit: 1 / (2 W Lm Lp).")
      .def("to_dict", [](const DetectorConfig& c) {
        py::dict d;
        d["W"] = c.window.W; d["Lm"] = c.window.Lm; d["Lp"] = c.window.Lp; d["S"] = c.S; d["T"] = c.T;
        d["D"] = c.D; d["stride"] = c.stride; d["angle_method"] = to_string(c.angle_method);
        d["rank"] = to_string(c.rank); d["candidates"] = c.candidates; d["depth_mm_per_count"] = c.depth_mm_per_count;
        d["footprint_check"] = c.footprint_check; d["footprint_margin"] = c.footprint_margin;
        d["cup_lip"] = c.cup.window.lip; d["cup_max_spread"] = c.cup.window.max_spread; d["cup_max_var"] = c.cup.window.max_var;
        d["cup_T"] = c.cup.T; d["cup_part_length"] = c.cup.part_length; d["cup_max_slope"] = c.cup.max_slope;
        d["cup_face_T"] = c.cup.face_T;
        return d;
      })
      .def("__eq__", [](const DetectorConfig& a, const DetectorConfig& b) {
        return a.window.W == b.window.W && a.window.Lm == b.window.Lm && a.window.Lp == b.window.Lp && a.S == b.S &&
               a.T == b.T && a.D == b.D && a.stride == b.stride && a.angle_method == b.angle_method &&
               a.rank == b.rank && a.candidates == b.candidates && a.depth_mm_per_count == b.depth_mm_per_count &&
               a.footprint_check == b.footprint_check && a.footprint_margin == b.footprint_margin &&
               a.cup.window.lip == b.cup.window.lip && a.cup.window.max_spread == b.cup.window.max_spread &&
               a.cup.window.max_var == b.cup.window.max_var && a.cup.T == b.cup.T &&
               a.cup.part_length == b.cup.part_length && a.cup.max_slope == b.cup.max_slope && a.cup.face_T == b.cup.face_T;
      })
      .def("__repr__", [](const DetectorConfig& c) {
        return "DetectorConfig(W=" + std::to_string(c.window.W) + ", Lm=" + std::to_string(c.window.Lm) +
               ", Lp=" + std::to_string(c.window.Lp) + ", S=" + std::to_string(c.S) + ", T=" +
               std::string(py::repr(py::float_(c.T))) + ", D=" + std::string(py::repr(py::float_(c.D))) +
               ", stride=" + std::to_string(c.stride) + ", angle_method='" + to_string(c.angle_method) + "', rank='" + to_string(c.rank) +
               "', candidates=" + std::to_string(c.candidates) +
               ", depth_mm_per_count=" + std::string(py::repr(py::float_(c.depth_mm_per_count))) + ")";
      });

  py::class_<FailureMemory>(m, "FailureMemory", R"doc(
Where grasps failed. A failure at (x, y) inhibits holdsites within `radius` pixels for the next
`images` images of the bin; a site failing `max_failures` times stays inhibited until clear().
Pass it to detect(); each detect() with a memory counts one image.
)doc")
      .def(py::init([](double radius, int images, int max_failures, int capacity) {
             return FailureMemory(FailureMemoryConfig{radius, images, max_failures, capacity});
           }),
           py::kw_only(), py::arg("radius") = 6.0, py::arg("images") = 3, py::arg("max_failures") = 2,
           py::arg("capacity") = 64)
      .def("record_failure", [](FailureMemory& f, double x, double y) {
             if (!std::isfinite(x) || !std::isfinite(y)) throw py::value_error("record_failure: x and y must be finite");
             return f.record_failure(static_cast<int>(std::lround(x)), static_cast<int>(std::lround(y)));
           }, py::arg("x"), py::arg("y"), "Records a failed grasp; returns True if the site is now inhibited for good.")
      .def("advance", &FailureMemory::advance, "Counts one image down (detect() does this itself).")
      .def("clear", &FailureMemory::clear)
      .def("inhibited", [](const FailureMemory& f, double x, double y) {
             return f.inhibited(static_cast<int>(std::lround(x)), static_cast<int>(std::lround(y)));
           }, py::arg("x"), py::arg("y"))
      .def_property_readonly("active_count", &FailureMemory::active_count)
      .def_property_readonly("dropped", &FailureMemory::dropped)
      .def_property_readonly("radius", [](const FailureMemory& f) { return f.config().radius; })
      .def_property_readonly("images", [](const FailureMemory& f) { return f.config().images; })
      .def_property_readonly("max_failures", [](const FailureMemory& f) { return f.config().max_failures; })
      .def_property_readonly("sites", [](const FailureMemory& f) {
        py::list out;
        for (int i = 0; i < f.size(); ++i) {
          const FailureSite& s = f.site(i);
          py::dict d;
          d["x"] = s.x; d["y"] = s.y; d["failures"] = s.failures; d["images_left"] = s.images_left;
          d["permanent"] = s.permanent; d["active"] = s.active();
          out.append(d);
        }
        return out;
      })
      .def("__len__", &FailureMemory::size);

  py::class_<PyDetector>(m, "Detector", R"doc(
A detector configured once for one image shape and dtype; detect() then allocates nothing in C++.
r0, r90 and magnitude are zero-copy int32 views of the last frame's clipped responses on the
output grid, in numerator units (multiply by response_scale for gray levels).
)doc")
      .def(py::init([](const DetectorConfig& c, py::tuple shape, const std::string& dtype) {
             if (shape.size() != 2) throw py::value_error("shape must be (rows, cols)");
             if (dtype != "uint8" && dtype != "uint16") throw py::value_error("dtype must be 'uint8' or 'uint16', got '" + dtype + "'");
             return std::make_unique<PyDetector>(c, shape[0].cast<int>(), shape[1].cast<int>(), dtype == "uint16");
           }),
           py::arg("config"), py::arg("shape"), py::arg("dtype") = "uint8")
      .def("detect", &PyDetector::detect, py::arg("image"), py::arg("memory") = py::none())
      .def("_detect_if_matching", &PyDetector::detect_if_matching, py::arg("image"), py::arg("memory") = py::none(),
           "detect(image, memory) if image is an array of the shape and dtype this detector was configured for, else None")
      .def("timings", &PyDetector::timings, py::arg("image"), py::arg("reps"),
           "detect() timed in C++, µs per call (benchmarks; no failure memory).")
      .def("set_footprint", [](PyDetector& d, double inner, double thickness, double width, double insertion, double falloff) {
             d.det().set_footprint(FingerFootprint{inner, thickness, width, insertion, falloff});
           }, py::kw_only(), py::arg("inner"), py::arg("thickness"), py::arg("width"), py::arg("insertion"), py::arg("falloff") = 0.0,
           "The finger footprints checked at every candidate (rank='clearance'): pixels from the centre to a finger's "
           "inner face, a finger's thickness along and width across the closing direction, and the fingertips' depth "
           "below the centre's surface in mm (config.footprint_margin adds to it). A candidate with a footprint sample "
           "higher than that (uint16 heights), or brighter than exp(-3 depth / falloff) of the centre's brightness "
           "(uint8 intensity; falloff: the image model's c_w, mm), ranks after every clear one. All zero: off.")
      .def("measure", &PyDetector::measure, py::arg("image"), py::arg("x"), py::arg("y"),
           "All four responses and both angle estimates at one pixel (experiments).")
      .def_property_readonly("r0", [](py::object self) { auto& d = self.cast<PyDetector&>(); return d.grid_view(d.det().filter().r0(), self); })
      .def_property_readonly("r90", [](py::object self) { auto& d = self.cast<PyDetector&>(); return d.grid_view(d.det().filter().r90(), self); })
      .def_property_readonly("magnitude", [](py::object self) { auto& d = self.cast<PyDetector&>(); return d.grid_view(d.det().filter().magnitude(), self); })
      .def_property_readonly("response_scale", [](const PyDetector& d) { return d.det().config().window.scale(); })
      .def_property_readonly("threshold_numerator", [](const PyDetector& d) { return d.det().threshold_numerator(); })
      .def_property_readonly("grid", [](const PyDetector& d) {
        const Grid& g = d.det().grid();
        py::dict out;
        out["x0"] = g.x0; out["y0"] = g.y0; out["stride"] = g.stride; out["width"] = g.width; out["height"] = g.height;
        return out;
      }, "Output grid: cell (i, j) is input pixel (x0 + stride*i, y0 + stride*j).")
      .def_property_readonly("ops", [](const PyDetector& d) { return d.det().ops(); }, "Operations the last frame executed.")
      .def_property_readonly("slices", [](const PyDetector& d) { return d.det().slices(); })
      .def_property_readonly("config", [](const PyDetector& d) { return d.det().config(); });

  m.def("pj_response", &pj_response, py::arg("image"), py::arg("W"), py::arg("Lm"), py::arg("Lp"),
        py::arg("angle_deg") = 0.0, py::arg("clip") = true, R"doc(
PJ filter response at every pixel, float32 gray levels, NaN where the window does not fit.
0 and 90 degrees use running sums; other angles direct rotated summation with bilinear reads.
)doc");
  m.def("cup_filter", [](const py::handle& obj, int lip, int max_spread, int max_var, int stride) {
    py::array a = checked_image(obj);
    if (is_u16(a)) throw py::value_error("image: the cup filter takes 8-bit gray images (uint8), got " + py_detail::describe(a));
    const int h = static_cast<int>(a.shape(0)), w = static_cast<int>(a.shape(1));
    CupFilter f(CupWindow{lip, max_spread, max_var}, w, h, stride);
    {
      py::gil_scoped_release release;
      f.run(Gray8View(static_cast<const std::uint8_t*>(a.data()), w, h));
    }
    const Grid& g = f.grid();
    py::array_t<std::int64_t> score({g.height, g.width});
    std::copy(f.score(), f.score() + g.size(), score.mutable_data());
    py::dict out;
    out["score"] = score;
    out["x0"] = g.x0, out["y0"] = g.y0, out["stride"] = g.stride;
    out["ops"] = f.ops();
    return out;
  }, py::arg("image"), py::arg("lip"), py::arg("max_spread"), py::arg("max_var"), py::arg("stride") = 1, R"doc(
The vacuum cup's holdsite filter (cup_filter.hpp) on a uint8 image: {score: int64 grid (the worst
block's sum, -1 where rejected), x0, y0, stride (grid cell (i, j) is pixel (x0 + stride*i,
y0 + stride*j)), ops}. holdsite.cup_filter.cup_response is its NumPy twin.
)doc");
  m.def("ordered_peaks", [](py::array_t<std::int32_t, py::array::c_style> values, int S, std::int32_t threshold, double D,
                            int x0, int y0, int stride, py::object mask) {
    if (values.ndim() != 2) throw py::value_error("values must be a 2-D int32 array");
    if (!(D >= 0.0) || !std::isfinite(D)) throw py::value_error("D must be a finite number >= 0");
    if (stride < 1) throw py::value_error("stride must be >= 1");
    py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast> m;
    if (!mask.is_none()) {
      m = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>::ensure(mask);
      if (!m || m.ndim() != 2 || m.shape(0) != values.shape(0) || m.shape(1) != values.shape(1))
        throw py::value_error("mask must have the shape of values");
    }
    PeakList list;
    list.configure(S, threshold, static_cast<std::int64_t>(std::ceil(D * D - 1e-9)));
    Grid g;
    g.x0 = x0; g.y0 = y0; g.stride = stride;
    g.width = static_cast<int>(values.shape(1));
    g.height = static_cast<int>(values.shape(0));
    for (int j = 0; j < g.height; ++j)
      list.scan_row(values.data() + static_cast<std::size_t>(j) * g.width,
                    mask.is_none() ? nullptr : m.data() + static_cast<std::size_t>(j) * g.width, g, j);
    py::list out;
    for (int i = 0; i < list.size(); ++i) out.append(py::make_tuple(list[i].magnitude, list[i].x, list[i].y));
    return out;
  }, py::arg("values"), py::arg("S"), py::arg("threshold"), py::arg("D"), py::arg("x0") = 0, py::arg("y0") = 0,
     py::arg("stride") = 1, py::arg("mask") = py::none(),
     "The paper's ordered peak list over any int32 image: [(value, x, y), ...] strongest first.");
  m.def("propose", [](const std::string& method, const py::handle& obj, const DetectorConfig& config, std::uint64_t seed,
                      FailureMemory* memory, py::object details) {
    py::array a = checked_image(obj);
    if (is_u16(a)) throw py::value_error("propose: baselines take 8-bit images");
    const int h = static_cast<int>(a.shape(0)), w = static_cast<int>(a.shape(1));
    std::unique_ptr<Proposer> p = make_proposer(proposer_method_from_string(method), config, w, h, seed);
    {
      py::gil_scoped_release release;
      if (p->begin(view_of<std::uint8_t>(a), memory))
        while (p->step()) {
        }
    }
    py::list out;
    for (int i = 0; i < p->count(); ++i) out.append(p->holdsite(i));
    if (!details.is_none()) {
      details["sees_parts"] = p->sees_parts();
      details["ops"] = p->ops();
    }
    return out;
  }, py::arg("method"), py::arg("image"), py::arg("config"), py::arg("seed") = 0, py::arg("memory") = nullptr, py::arg("details") = py::none(),
     "Holdsites from a vision strategy: 'pj' (the detector), 'cup' (the vacuum cup's proposer), or the baselines 'blind' and 'brightest'. "
     "details (a dict) gets sees_parts (the frame shows parts, proposed or not: the bin is not empty) and ops.");
  m.def("proposer_methods", [] {
    py::list out;
    for (ProposerMethod m : {ProposerMethod::Pj, ProposerMethod::Blind, ProposerMethod::Brightest, ProposerMethod::Cup}) out.append(to_string(m));
    return out;
  }, "The vision strategies a controller can run ([detector] method), in the C++ enum's order.");
  m.def("check_image", [](const py::handle& obj) { return checked_image(obj); }, py::arg("image"),
        "Returns the array unchanged if it is a valid image (2-D, C-contiguous, uint8/uint16, non-empty); raises otherwise.");
  m.def("paper_angle", [](double r0, double r90, double r45, double r135) {
    const AngleEstimate e = paper_angle(r0, r90, r45, r135);
    return py::make_tuple(e.angle_deg, e.ambiguous);
  }, py::arg("r0"), py::arg("r90"), py::arg("r45"), py::arg("r135"));
  m.def("steerable_angle", &steerable_angle, py::arg("r0"), py::arg("r90"), py::arg("r45"), py::arg("r135"));
  m.def("two_filter_angle", &two_filter_angle, py::arg("r0"), py::arg("r90"));
  m.def("depth_to_height", [](const py::handle& obj) {
    py::array a = checked_image(obj);
    if (!is_u16(a)) throw py::value_error("depth_to_height: expected uint16 depth counts (0 = no data), got " + py_detail::describe(a));
    const int h = static_cast<int>(a.shape(0)), w = static_cast<int>(a.shape(1));
    py::array_t<std::uint16_t> out({h, w});
    long missing;
    {
      py::gil_scoped_release release;
      missing = depth_to_height(static_cast<const std::uint16_t*>(a.data()), w, h, out.mutable_data());
    }
    return py::make_tuple(out, missing);
  }, py::arg("depth"),
     "A depth camera's frame as the controller's PJ filter reads it (holdsite/vision/depth.hpp): height counts "
     "65535 - d, no-data pixels filled with the lower of the valid heights beside them; returns (heights, no-data pixels).");
  using F64 = py::array_t<double, py::array::c_style | py::array::forcecast>;
  using U8 = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>;
  m.def("graspability_maps", [](F64 heights, F64 levels, double insertion, U8 contact, U8 collision, F64 kernel) {
    if (heights.ndim() != 2) throw py::value_error("graspability_maps: heights must be 2-D, got " + std::to_string(heights.ndim()) + "-D");
    if (levels.ndim() != 1 || kernel.ndim() != 1) throw py::value_error("graspability_maps: levels and kernel must be 1-D");
    if (contact.ndim() != 3 || collision.ndim() != 3 || contact.shape(0) != collision.shape(0) ||
        contact.shape(1) != contact.shape(2) || collision.shape(1) != contact.shape(1) || collision.shape(2) != contact.shape(2))
      throw py::value_error("graspability_maps: contact and collision masks must both be (angles, m, m)");
    GraspabilityInput in;
    in.heights = heights.data(), in.height = static_cast<int>(heights.shape(0)), in.width = static_cast<int>(heights.shape(1));
    in.levels = levels.data(), in.num_levels = static_cast<int>(levels.shape(0)), in.insertion = insertion;
    in.contact = contact.data(), in.collision = collision.data();
    in.num_angles = static_cast<int>(contact.shape(0)), in.mask_size = static_cast<int>(contact.shape(1));
    in.kernel = kernel.data(), in.kernel_size = static_cast<int>(kernel.shape(0));
    py::array_t<float> out({static_cast<py::ssize_t>(in.num_levels), static_cast<py::ssize_t>(in.num_angles),
                            static_cast<py::ssize_t>(in.height), static_cast<py::ssize_t>(in.width)});
    try {
      py::gil_scoped_release release;
      graspability_maps(in, out.mutable_data());
    } catch (const std::invalid_argument& e) {
      throw py::value_error(e.what());
    }
    return out;
  }, py::arg("heights"), py::arg("levels"), py::arg("insertion"), py::arg("contact"), py::arg("collision"), py::arg("kernel"),
     "The graspability of every level and angle, smoothed (holdsite/vision/graspability.hpp; the NumPy twin is "
     "holdsite.graspability.graspability_maps_numpy): (levels, angles, H, W) float32.");
}
