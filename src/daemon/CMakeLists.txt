# The two daemons. Where they are installed and how they find liblcm: holdsite_install_daemons
# (cmake/Dependencies.cmake).
add_executable(holdsited holdsited.cpp)
target_link_libraries(holdsited PRIVATE holdsite_control holdsite_warnings)
target_compile_definitions(holdsited PRIVATE HOLDSITE_VERSION="${PROJECT_VERSION}")
set(_daemons holdsited)

if(TARGET holdsite_cellserver)
  add_executable(holdsite-sim holdsite_sim.cpp)
  target_link_libraries(holdsite-sim PRIVATE holdsite_cellserver holdsite_warnings)
  target_compile_definitions(holdsite-sim PRIVATE HOLDSITE_VERSION="${PROJECT_VERSION}")
  list(APPEND _daemons holdsite-sim)
endif()

holdsite_install_daemons(${_daemons})
