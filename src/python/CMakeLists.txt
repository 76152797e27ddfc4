find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
# pybind11 from PyPI (>= 2.12). Debian's pybind11-dev 2.10 misreads NumPy 2 arrays.
find_package(pybind11 2.12 CONFIG REQUIRED)

python_add_library(_core MODULE
  module.cpp
  holdsite_object.cpp
  vision_bindings.cpp
  io_bindings.cpp
  mf_bindings.cpp
  control_bindings.cpp
  WITH_SOABI)
target_link_libraries(_core PRIVATE pybind11::headers holdsite_vision holdsite_io holdsite_mf holdsite_control holdsite_warnings)
# liblcm.so is PyPI lcm's, in <site-packages>/lib; _core sits in <site-packages>/holdsite.
holdsite_set_lcm_rpath(_core holdsite)
target_compile_definitions(_core PRIVATE HOLDSITE_VERSION="${PROJECT_VERSION}"
  HOLDSITE_CXX_FLAGS="${HOLDSITE_CXX_FLAGS_DESCRIPTION}")
if(TARGET holdsite_sim)
  target_sources(_core PRIVATE sim_bindings.cpp)
  target_link_libraries(_core PRIVATE holdsite_sim)
  target_compile_definitions(_core PRIVATE HOLDSITE_WITH_SIM=1)
  target_sources(_core PRIVATE cellserver_bindings.cpp)
  target_link_libraries(_core PRIVATE holdsite_cellserver)
endif()
install(TARGETS _core DESTINATION holdsite)
