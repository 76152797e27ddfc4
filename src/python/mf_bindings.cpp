#include <pybind11/complex.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <memory>
#include <string>
#include <vector>

#include "common.hpp"
#include "holdsite/mf/matched_filter.hpp"
#include "holdsite/models.hpp"
#include "holdsite/vision/design.hpp"
#include "holdsite/vision/rescore.hpp"

namespace py = pybind11;
using namespace holdsite;

namespace {

MFNormalization parse_norm(const std::string& s) {
  if (s == "none") return MFNormalization::None;
  if (s == "ncc") return MFNormalization::NCC;
  throw py::value_error("normalize must be 'none' or 'ncc', got '" + s + "'");
}

}  // namespace

void init_mf(py::module_& m) {
  m.def("read_filter_file", [](const std::string& path) {
    const FilterFile f = read_filter_file(path);
    py::dict d;
    d["part"] = f.part, d["score"] = to_string(f.score), d["W"] = f.W, d["Lm"] = f.Lm, d["Lp"] = f.Lp;
    py::array_t<double> t({f.rows, f.cols});
    std::copy(f.templ.begin(), f.templ.end(), t.mutable_data());
    d["template"] = t;
    return d;
  }, py::arg("path"), "The C++ reader of a filter file (what holdsited loads): part, score, W, Lm, Lp, template.");

  m.def("part_models", []() {
    py::dict parts;
    for (const models::PartSection* p : models::kParts) {
      py::dict d;
      d["width"] = p->width, d["height"] = p->height, d["reflectance"] = p->reflectance, d["top_length"] = p->top_length;
      d["shape"] = p->shape == models::SectionShape::Round ? "round" : "box";
      parts[p->name] = d;
    }
    py::dict out;
    out["parts"] = parts;
    out["finger_thickness"] = models::kFingerThickness, out["finger_width"] = models::kFingerWidth;
    out["gain"] = models::kGain, out["cos_exponent"] = models::kCosExponent, out["c_w"] = models::kCw;
    out["blur_sigma_128"] = models::kBlurSigma128;
    out["blur_sigma_m"] = models::kBlurSigmaM;
    py::dict hands;
    for (const models::HandModel* h : models::kHands) {
      py::dict d;
      d["kind"] = h->kind == models::HandKind::Vacuum ? "vacuum" : "jaws";
      d["max_opening"] = h->max_opening, d["open_width"] = h->open_width;
      d["finger_thickness"] = h->finger_thickness, d["finger_width"] = h->finger_width, d["length"] = h->length;
      d["palm_length"] = h->palm_length, d["palm_width"] = h->palm_width;
      d["grip_force_max"] = h->grip_force_max, d["grip_force_default"] = h->grip_force_default, d["grip_force"] = h->grip_force, d["finger_speed"] = h->finger_speed;
      d["proximity_range"] = h->proximity_range;
      d["effective_diameter"] = h->effective_diameter, d["vacuum_kpa"] = h->vacuum_kpa, d["bellows_stroke"] = h->bellows_stroke;
      d["bellows_tilt_deg"] = h->bellows_tilt_deg, d["lip_compliance"] = h->lip_compliance, d["lip_stretch"] = h->lip_stretch;
      d["suction_force"] = h->kind == models::HandKind::Vacuum ? models::suction_force(*h) : 0.0;
      hands[h->name] = d;
    }
    out["hands"] = hands;
    py::dict changer;  // hand "both": the tool changer
    changer["tools"] = py::make_tuple(models::kChangerTools[0]->name, models::kChangerTools[1]->name);
    changer["station"] = py::make_tuple(models::kToolStation[0], models::kToolStation[1], models::kToolStation[2]);
    changer["unlock_seconds"] = models::kToolUnlockSeconds, changer["lock_seconds"] = models::kToolLockSeconds;
    changer["nest_shift_seconds"] = models::kToolNestShiftSeconds, changer["change_seconds"] = models::kToolChangeSeconds;
    out["tool_changer"] = changer;
    return out;
  }, "The cell's shared models (holdsite/models.hpp): parts' graspable sections, the default fingers, the hands, the image model.");

  m.def("design_filter", [](const std::string& part, double m_per_px, double opening, int image_size, int pad, double finger_thickness,
                            double finger_width, bool height) {
    DesignGeometry g = DesignGeometry::of(part, opening, m_per_px, image_size, height);
    if (finger_thickness > 0) g.finger_thickness = finger_thickness;
    if (finger_width > 0) g.finger_width = finger_width;
    const DesignedFilter f = design_filter(g, pad);
    py::dict d;
    d["part"] = f.part, d["m_per_px"] = f.m_per_px, d["rendered_width_px"] = f.rendered_width_px;
    d["W"] = f.W, d["Lm"] = f.Lm, d["Lp"] = f.Lp;
    py::array_t<double> P({f.rows, f.cols}), h({f.rows, f.cols});
    std::copy(f.pattern.begin(), f.pattern.end(), P.mutable_data());
    std::copy(f.templ.begin(), f.templ.end(), h.mutable_data());
    d["pattern"] = P, d["template"] = h;
    return d;
  }, py::arg("part"), py::arg("m_per_px"), py::arg("opening"), py::arg("image_size") = 128, py::arg("pad") = 1,
     py::arg("finger_thickness") = 0.0, py::arg("finger_width") = 0.0, py::arg("height") = false,
     "The controller's design (C++, design.hpp) of `part`'s filter at m_per_px under a hand opened to `opening` m "
     "(fingers: the default hand's unless given, m; height: for a depth camera, the pattern in mm of height): "
     "part, m_per_px, rendered_width_px, W, Lm, Lp, pattern, template. A bad input raises ValueError naming it.");

  py::class_<Rescorer>(m, "Rescorer", R"doc(
The controller's rescoring stage (C++, rescore.hpp): Rescorer(template, score='ncc'|'mf').
score(image, x, y, angle_deg) reads the image (uint8, or a uint16 height image) in the template's frame at the holdsite and
returns the NCC or filter-output score; ops counts the operations charged on the simulated clock.
)doc")
      .def(py::init([](py::array_t<double, py::array::c_style | py::array::forcecast> t, const std::string& score) {
             if (t.ndim() != 2) throw py::value_error("template must be 2-D, got " + std::to_string(t.ndim()) + "-D");
             std::vector<double> v(t.data(), t.data() + t.size());
             return Rescorer(v, static_cast<int>(t.shape(0)), static_cast<int>(t.shape(1)), rescore_score_from_string(score));
           }),
           py::arg("template"), py::arg("score") = "ncc")
      .def("score", [](Rescorer& r, const py::handle& obj, double x, double y, double angle_deg) {
        py::array a = py_detail::checked_image(obj);
        if (py_detail::is_u16(a)) return r.score(py_detail::view_of<std::uint16_t>(a), x, y, angle_deg);  // a height image
        return r.score(py_detail::view_of<std::uint8_t>(a), x, y, angle_deg);
      }, py::arg("image"), py::arg("x"), py::arg("y"), py::arg("angle_deg"))
      .def("set_jaw_check", &Rescorer::set_jaw_check, py::arg("W"), py::arg("Lm"), py::arg("Lp"), py::arg("min_clearance"),
      "On a height image: a candidate whose either jaw band comes within min_clearance (image units) of the plus "
      "band's mean scores 2 less (0: off).")
      .def("set_section_check", &Rescorer::set_section_check, py::arg("half_rows"), py::arg("max_drop"),
      "On a height image: a candidate whose plus band, row by row for half_rows either way of its centre, falls more than "
      "max_drop (image units) below its mean over the jaw window scores 2 less (0 rows: off; after set_jaw_check).")
      .def_property_readonly("ops", &Rescorer::ops);

  py::class_<MatchedFilter>(m, "MatchedFilter", R"doc(
General matched filter H = P* / W (Eq. 7) for one image shape, applied with OpenCV's DFT.

MatchedFilter(pattern, image_shape, noise_psd=None): pattern is a 2-D float array (its centre is
((rows-1)//2, (cols-1)//2)); noise_psd, if given, has shape dft_shape with DC at [0, 0] (see
holdsite.matched.estimate_noise_psd). apply(image, normalize='none'|'ncc') returns float32
responses at every pixel, NaN where the pattern does not fit.
)doc")
      .def(py::init([](py::array_t<double, py::array::c_style | py::array::forcecast> pattern, py::tuple shape,
                       py::object psd) {
             if (pattern.ndim() != 2) throw py::value_error("pattern must be 2-D, got " + std::to_string(pattern.ndim()) + "-D");
             if (shape.size() != 2) throw py::value_error("image_shape must be (rows, cols)");
             std::vector<double> p(pattern.data(), pattern.data() + pattern.size());
             auto mf = std::make_unique<MatchedFilter>(p, static_cast<int>(pattern.shape(1)), static_cast<int>(pattern.shape(0)),
                                                       shape[1].cast<int>(), shape[0].cast<int>());
             if (!psd.is_none()) {
               auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(psd);
               if (!a || a.ndim() != 2 || a.shape(0) != mf->dft_height() || a.shape(1) != mf->dft_width())
                 throw py::value_error("noise_psd must have shape (" + std::to_string(mf->dft_height()) + ", " +
                                       std::to_string(mf->dft_width()) + ") (the DFT shape)");
               mf->set_noise_psd(std::vector<double>(a.data(), a.data() + a.size()));
             }
             return mf;
           }),
           py::arg("pattern"), py::arg("image_shape"), py::arg("noise_psd") = py::none())
      .def_property_readonly("dft_shape", [](const MatchedFilter& f) { return py::make_tuple(f.dft_height(), f.dft_width()); })
      .def("transfer", [](const MatchedFilter& f) {
        const auto t = f.transfer();
        py::array_t<std::complex<double>> out({f.dft_height(), f.dft_width()});
        std::copy(t.begin(), t.end(), out.mutable_data());
        return out;
      }, "H = conj(P) / W on the DFT grid.")
      .def("apply", [](MatchedFilter& f, const py::handle& obj, const std::string& normalize) {
        py::array a = py_detail::checked_image(obj);
        const MFNormalization norm = parse_norm(normalize);
        py::array_t<float> out({a.shape(0), a.shape(1)});
        bool ok;
        {
          py::gil_scoped_release release;
          ok = py_detail::is_u16(a) ? f.apply(py_detail::view_of<std::uint16_t>(a), norm, out.mutable_data())
                                    : f.apply(py_detail::view_of<std::uint8_t>(a), norm, out.mutable_data());
        }
        if (!ok) throw py::value_error("image: shape " + py_detail::describe(a) + " differs from the filter's image_shape");
        return out;
      }, py::arg("image"), py::arg("normalize") = "none");
}
