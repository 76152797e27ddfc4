# Third-party dependencies, all from Debian packages except pybind11 (PyPI).
#
# Debian's split OpenCV -dev packages ship neither OpenCVConfig.cmake nor opencv4.pc, so the
# three modules we use are found by path and wrapped in imported targets.

find_package(Eigen3 3.3 REQUIRED NO_MODULE)

find_path(HOLDSITE_OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
foreach(mod core imgproc imgcodecs)
  find_library(HOLDSITE_OPENCV_${mod}_LIBRARY opencv_${mod} REQUIRED)
  if(NOT TARGET holdsite::opencv_${mod})
    add_library(holdsite::opencv_${mod} UNKNOWN IMPORTED)
    set_target_properties(holdsite::opencv_${mod} PROPERTIES
      IMPORTED_LOCATION "${HOLDSITE_OPENCV_${mod}_LIBRARY}"
      INTERFACE_INCLUDE_DIRECTORIES "${HOLDSITE_OPENCV_INCLUDE_DIR}")
  endif()
endforeach()
set_property(TARGET holdsite::opencv_imgproc APPEND PROPERTY INTERFACE_LINK_LIBRARIES holdsite::opencv_core)
set_property(TARGET holdsite::opencv_imgcodecs APPEND PROPERTY INTERFACE_LINK_LIBRARIES holdsite::opencv_core)

# ODE 0.16 from Debian is built in double precision (dDOUBLE is hard-wired in precision.h):
# define nothing about precision here.
find_path(HOLDSITE_ODE_INCLUDE_DIR ode/ode.h)
find_library(HOLDSITE_ODE_LIBRARY ode)
if(HOLDSITE_ODE_INCLUDE_DIR AND HOLDSITE_ODE_LIBRARY AND NOT TARGET holdsite::ode)
  add_library(holdsite::ode UNKNOWN IMPORTED)
  set_target_properties(holdsite::ode PROPERTIES
    IMPORTED_LOCATION "${HOLDSITE_ODE_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${HOLDSITE_ODE_INCLUDE_DIR}")
endif()

# LCM from PyPI (`lcm>=1.5`, installed into the venv by scripts/setup.sh). Its wheel puts
# lcmConfig.cmake in <site-packages>/lib/lcm/cmake and liblcm.so in <site-packages>/lib. We ask
# the interpreter where that is instead of trusting whatever CMAKE_PREFIX_PATH holds, and
# never fall back to Debian's LCM 1.3 (no CMake config, no Python module).
find_package(Python 3.11 REQUIRED COMPONENTS Interpreter)
if(NOT lcm_DIR)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c
      "import lcm, os; print(os.path.join(os.path.dirname(os.path.dirname(lcm.__file__)), 'lib', 'lcm', 'cmake'))"
    OUTPUT_VARIABLE HOLDSITE_LCM_CMAKE_DIR OUTPUT_STRIP_TRAILING_WHITESPACE
    RESULT_VARIABLE _holdsite_lcm_rc ERROR_QUIET)
  if(NOT _holdsite_lcm_rc EQUAL 0 OR NOT EXISTS "${HOLDSITE_LCM_CMAKE_DIR}/lcmConfig.cmake")
    message(FATAL_ERROR "holdsite: LCM not found for ${Python_EXECUTABLE}: `pip install 'lcm>=1.5'` into "
      "that environment (scripts/setup.sh does), or pass -Dlcm_DIR=<dir with lcmConfig.cmake>")
  endif()
  set(lcm_DIR "${HOLDSITE_LCM_CMAKE_DIR}" CACHE PATH "Directory of PyPI lcm's lcmConfig.cmake")
endif()
find_package(lcm 1.5 CONFIG REQUIRED NO_DEFAULT_PATH PATHS "${lcm_DIR}")
get_target_property(HOLDSITE_LCM_GEN lcm-gen IMPORTED_LOCATION_RELEASE)
get_target_property(_holdsite_liblcm lcm IMPORTED_LOCATION_RELEASE)
get_filename_component(HOLDSITE_LCM_LIBDIR "${_holdsite_liblcm}" DIRECTORY)
message(STATUS "holdsite: LCM ${lcm_VERSION}: lcm-gen ${HOLDSITE_LCM_GEN}, liblcm in ${HOLDSITE_LCM_LIBDIR}")
