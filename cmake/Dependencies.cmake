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

# LCM from PyPI (`lcm>=1.5`: in [build-system] requires, so pip's isolated build environment
# holds it; scripts/setup.sh installs it into .venv). Its wheel puts lcmConfig.cmake in
# <site-packages>/lib/lcm/cmake and liblcm.so in <site-packages>/lib. We ask the interpreter where
# that is instead of trusting whatever CMAKE_PREFIX_PATH holds, and never fall back to Debian's
# LCM 1.3 (no CMake config, no Python module). The answer is asked again at every configure: an
# isolated build environment is deleted after the build, so a cached path may point nowhere (or
# at another environment's lcm). Only an lcm_DIR given by hand (-Dlcm_DIR=...) is kept.
find_package(Python 3.11 REQUIRED COMPONENTS Interpreter)
if(NOT lcm_DIR OR lcm_DIR STREQUAL "${_HOLDSITE_LCM_DIR_FOUND}")
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c
      "import lcm, os; print(os.path.join(os.path.dirname(os.path.dirname(lcm.__file__)), 'lib', 'lcm', 'cmake'))"
    OUTPUT_VARIABLE HOLDSITE_LCM_CMAKE_DIR OUTPUT_STRIP_TRAILING_WHITESPACE
    RESULT_VARIABLE _holdsite_lcm_rc ERROR_QUIET)
  if(NOT _holdsite_lcm_rc EQUAL 0 OR NOT EXISTS "${HOLDSITE_LCM_CMAKE_DIR}/lcmConfig.cmake")
    message(FATAL_ERROR "holdsite: LCM not found for ${Python_EXECUTABLE}: `pip install .` gets it "
      "itself (it is a build requirement); a build without isolation needs `pip install 'lcm>=1.5'` "
      "into that environment first (scripts/setup.sh does), or -Dlcm_DIR=<dir with lcmConfig.cmake>")
  endif()
  set(lcm_DIR "${HOLDSITE_LCM_CMAKE_DIR}" CACHE PATH "Directory of PyPI lcm's lcmConfig.cmake" FORCE)
  set(_HOLDSITE_LCM_DIR_FOUND "${HOLDSITE_LCM_CMAKE_DIR}" CACHE INTERNAL "lcm_DIR as found from Python")
endif()
find_package(lcm 1.5 CONFIG REQUIRED NO_DEFAULT_PATH PATHS "${lcm_DIR}")
get_target_property(HOLDSITE_LCM_GEN lcm-gen IMPORTED_LOCATION_RELEASE)
get_target_property(_holdsite_liblcm lcm IMPORTED_LOCATION_RELEASE)
get_filename_component(HOLDSITE_LCM_LIBDIR "${_holdsite_liblcm}" DIRECTORY)
message(STATUS "holdsite: LCM ${lcm_VERSION}: lcm-gen ${HOLDSITE_LCM_GEN}, liblcm in ${HOLDSITE_LCM_LIBDIR}")

# Where installed binaries find liblcm.so.1. In a wheel (SKBUILD) everything that links lcm lies in
# the same site-packages as PyPI lcm's lib/, whatever the install scheme (venv, --user, --target,
# dist-packages), so a path relative to the binary itself ($ORIGIN) always holds and no build or
# Python-version path is written into it. A plain `cmake --install` links the lcm found above,
# wherever it is: its absolute directory.
#   holdsite_set_lcm_rpath(<target> <dir of the installed file, relative to site-packages>)
function(holdsite_set_lcm_rpath target installed_dir)
  if(SKBUILD)
    file(RELATIVE_PATH _rel "/site-packages/${installed_dir}" "/site-packages/lib")
    set(_rpath "$ORIGIN/${_rel}")
  else()
    set(_rpath "${HOLDSITE_LCM_LIBDIR}")
  endif()
  set_target_properties(${target} PROPERTIES INSTALL_RPATH "${_rpath}" BUILD_RPATH "${HOLDSITE_LCM_LIBDIR}")
endfunction()

# The daemons (holdsited, holdsite-sim). A wheel puts them in the package, holdsite/bin/, not in
# the scripts dir: the scripts dir's place relative to site-packages depends on the install scheme
# and the Python version (bin/ vs lib/python3.X/site-packages), so no RUNPATH written at build time
# could find liblcm from there. The scripts dir gets a small launcher of each instead
# (cmake/daemon_launcher.py.in). A plain CMake install puts the executables in bin/.
function(holdsite_install_daemons)
  foreach(t IN LISTS ARGN)
    if(SKBUILD)
      holdsite_set_lcm_rpath(${t} holdsite/bin)
      set(HOLDSITE_DAEMON "${t}")
      configure_file("${CMAKE_CURRENT_FUNCTION_LIST_DIR}/daemon_launcher.py.in" "${CMAKE_CURRENT_BINARY_DIR}/launchers/${t}" @ONLY)
      install(PROGRAMS "${CMAKE_CURRENT_BINARY_DIR}/launchers/${t}" DESTINATION "${SKBUILD_SCRIPTS_DIR}")
    else()
      holdsite_set_lcm_rpath(${t} bin)
    endif()
  endforeach()
  if(SKBUILD)
    install(TARGETS ${ARGN} DESTINATION holdsite/bin)
  else()
    install(TARGETS ${ARGN} DESTINATION bin)
  endif()
endfunction()
