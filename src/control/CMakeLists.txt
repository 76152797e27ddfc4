# The controller: executive, vision task, dual-bin cycle, camera model, configuration.
add_library(holdsite_control STATIC
  executive.cpp
  vision_task.cpp
  external_vision.cpp
  camera_model.cpp
  calibration_file.cpp
  cycle.cpp
  controller.cpp
  checkpoint.cpp
  config.cpp
  designed.cpp
  tool_chooser.cpp)
target_include_directories(holdsite_control PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(holdsite_control PUBLIC holdsite_vision holdsite_transport holdsite_msgs PRIVATE Eigen3::Eigen holdsite_warnings)
