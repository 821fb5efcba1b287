# graspd's server library (the RPC handlers, the solve queue, request logging, metrics, security,
# the connection gate, reflection) and the graspd executable. Conversions, request validation and the
# hand registry are grasp::wire's (proto/README.md), which the clients and tests share.
add_library(grasp_server STATIC
  connection_gate.cc
  frame_mailbox.cc
  metrics.cc
  reflection.cc
  request_log.cc
  security.cc
  service.cc
  solve_queue.cc)
add_library(grasp::server ALIAS grasp_server)
target_include_directories(grasp_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# prometheus-cpp: the metrics registry (core) in the library, its HTTP endpoint (pull) in graspd.
find_package(prometheus-cpp CONFIG REQUIRED)
# OpenSSL (gRPC's own): the TLS key pair is checked at start-up (security.cc).
find_package(OpenSSL REQUIRED)
target_link_libraries(grasp_server PUBLIC grasp::wire grasp::core grasp::proto grasp_reflection_proto gRPC::grpc++
                      spdlog::spdlog
                      PRIVATE prometheus-cpp::core OpenSSL::SSL)
# graspd_build_info's labels.
set_source_files_properties(metrics.cc PROPERTIES COMPILE_DEFINITIONS
  "GRASPPLAN_VERSION=\"${PROJECT_VERSION}\";GRASPPLAN_BUILD_TYPE=\"$<IF:$<CONFIG:>,none,$<CONFIG>>\"")
grasp_target_warnings(grasp_server)

add_executable(graspd main.cc)
target_link_libraries(graspd PRIVATE grasp::server CLI11::CLI11 prometheus-cpp::pull)
grasp_target_warnings(graspd)
target_compile_definitions(graspd PRIVATE GRASPPLAN_VERSION="${PROJECT_VERSION}")

install(TARGETS graspd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
