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
