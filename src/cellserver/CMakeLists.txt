# The simulated cell served over messages (needs the sim, hence ODE).
add_library(holdsite_cellserver STATIC cell_server.cpp)
target_include_directories(holdsite_cellserver PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(holdsite_cellserver PUBLIC holdsite_sim holdsite_control holdsite_msgs PRIVATE holdsite_warnings)
