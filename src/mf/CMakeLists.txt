# The general matched filter (Fourier domain): OpenCV's DFT, kept out of the dependency-free
# PJ vision core.
add_library(holdsite_mf STATIC matched_filter.cpp)
target_include_directories(holdsite_mf PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(holdsite_mf PUBLIC holdsite::opencv_core PRIVATE holdsite_warnings)
