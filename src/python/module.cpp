// The one compiled extension, holdsite._core. Each concept registers its bindings from its own
// file; python/holdsite/ re-exports them under friendlier names.
#include <pybind11/pybind11.h>

#include "holdsite/error.hpp"

namespace py = pybind11;

void init_vision(py::module_& m);
void init_io(py::module_& m);
void init_mf(py::module_& m);
void init_control(py::module_& m);
#ifdef HOLDSITE_WITH_SIM
void init_sim(py::module_& m);
void init_cellserver(py::module_& m);
#endif

PYBIND11_MODULE(_core, m) {
  m.doc() = "holdsite C++ core: PJ matched-filter vision, image I/O, controller and message bus, the simulated cell";
  m.attr("__version__") = HOLDSITE_VERSION;
  m.attr("build_flags") = HOLDSITE_CXX_FLAGS;
  py::register_exception<holdsite::ConfigError>(m, "ConfigError", PyExc_ValueError);
  init_vision(m);
  init_io(m);
  init_mf(m);
  init_control(m);
#ifdef HOLDSITE_WITH_SIM
  init_sim(m);
  init_cellserver(m);
#endif
}
