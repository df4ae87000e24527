# ttvla_openpi: the openpi policy-server protocol (msgpack with numpy arrays over a websocket),
# the mapping between the cell's observations and actions and a server's, and the action queue.
# No DDS: services/policy_bridge wires it to the topics.
# Header-only: msgpack-cxx (without Boost), websocketpp on Boost.Asio.
find_path(TTVLA_MSGPACK_INCLUDE msgpack.hpp)
find_path(TTVLA_WEBSOCKETPP_INCLUDE websocketpp/client.hpp)
find_package(Boost REQUIRED)
if(NOT TTVLA_MSGPACK_INCLUDE OR NOT TTVLA_WEBSOCKETPP_INCLUDE)
  message(FATAL_ERROR "msgpack-cxx or websocketpp not found: install libmsgpack-cxx-dev and libwebsocketpp-dev "
                      "(deploy/install-deps.sh)")
endif()
add_library(ttvla_openpi src/codec.cpp src/mapping.cpp src/client.cpp src/canned_server.cpp)
target_include_directories(ttvla_openpi PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                           PRIVATE ${TTVLA_MSGPACK_INCLUDE} ${TTVLA_WEBSOCKETPP_INCLUDE})
target_link_libraries(ttvla_openpi PRIVATE yaml-cpp opencv_imgproc Boost::headers Threads::Threads)
target_compile_definitions(ttvla_openpi PRIVATE MSGPACK_NO_BOOST)
