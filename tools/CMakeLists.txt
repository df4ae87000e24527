# Project tools (not services): the asset generator.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/make_assets.cpp)
  add_executable(ttvla-make-assets make_assets.cpp)
  target_link_libraries(ttvla-make-assets PRIVATE ttvla_sim opencv_imgcodecs yaml-cpp)
endif()
