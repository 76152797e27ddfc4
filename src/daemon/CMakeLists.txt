# The two daemons. The wheel installs them into the environment's bin (scikit-build-core's
# scripts dir); they find PyPI lcm's liblcm.so through their RUNPATH: relative to bin/ in a
# venv (<venv>/lib/pythonX.Y/site-packages/lib), and the absolute directory found at configure.
find_package(Python 3.11 REQUIRED COMPONENTS Interpreter)
set(HOLDSITE_DAEMON_RPATH
  "$ORIGIN/../lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/site-packages/lib;${HOLDSITE_LCM_LIBDIR}")

add_executable(holdsited holdsited.cpp)
target_link_libraries(holdsited PRIVATE holdsite_control holdsite_warnings)
target_compile_definitions(holdsited PRIVATE HOLDSITE_VERSION="${PROJECT_VERSION}")
set_target_properties(holdsited PROPERTIES INSTALL_RPATH "${HOLDSITE_DAEMON_RPATH}" BUILD_RPATH "${HOLDSITE_LCM_LIBDIR}")
set(_daemons holdsited)

if(TARGET holdsite_cellserver)
  add_executable(holdsite-sim holdsite_sim.cpp)
  target_link_libraries(holdsite-sim PRIVATE holdsite_cellserver holdsite_warnings)
  target_compile_definitions(holdsite-sim PRIVATE HOLDSITE_VERSION="${PROJECT_VERSION}")
  set_target_properties(holdsite-sim PROPERTIES INSTALL_RPATH "${HOLDSITE_DAEMON_RPATH}" BUILD_RPATH "${HOLDSITE_LCM_LIBDIR}")
  list(APPEND _daemons holdsite-sim)
endif()

if(DEFINED SKBUILD_SCRIPTS_DIR)
  install(TARGETS ${_daemons} DESTINATION "${SKBUILD_SCRIPTS_DIR}")
else()
  install(TARGETS ${_daemons} DESTINATION bin)
endif()
