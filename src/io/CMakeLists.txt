# Image files and overlays. OpenCV is confined to this library (and the benchmark baselines):
# the vision core itself depends on nothing.
add_library(holdsite_io STATIC image_io.cpp overlay.cpp)
target_include_directories(holdsite_io PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(holdsite_io PUBLIC holdsite_vision PRIVATE holdsite::opencv_imgcodecs holdsite::opencv_imgproc holdsite_warnings)
