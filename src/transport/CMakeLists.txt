# The message transport (interface, LCM implementation) and the daemons' shared start-up. The
# controller and the simulated cell's server both link it; it knows neither.
add_library(holdsite_transport STATIC lcm_transport.cpp daemon.cpp)
target_include_directories(holdsite_transport PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(holdsite_transport PUBLIC holdsite_msgs PRIVATE holdsite_warnings)
