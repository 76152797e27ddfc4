add_library(holdsite_vision STATIC
  pj_filter.cpp
  cup_filter.cpp
  cup_proposer.cpp
  peaks.cpp
  orientation.cpp
  failure_memory.cpp
  detector_config.cpp
  detector.cpp
  baselines.cpp
  proposer.cpp
  rescore.cpp
  design.cpp
  depth.cpp
  graspability.cpp)
target_include_directories(holdsite_vision PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(holdsite_vision PRIVATE holdsite_warnings)
