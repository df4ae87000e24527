# Services: thin mains that wire a core library to DDS topics. Services never include each other.
add_subdirectory(bridge)
foreach(service sim expert inference reward learner policy_bridge)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${service}/CMakeLists.txt)
    add_subdirectory(${service})
  endif()
endforeach()
