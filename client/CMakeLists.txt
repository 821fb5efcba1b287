# grasp::client, the typed C++ client library, and the graspctl command line.
add_library(grasp_client STATIC grasp_client.cc)
add_library(grasp::client ALIAS grasp_client)
target_include_directories(grasp_client PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/graspplan>)
target_link_libraries(grasp_client PUBLIC grasp::proto gRPC::grpc++)
grasp_target_warnings(grasp_client)

# Pictures of an answer (graspctl render): the hand's forward kinematics from the core, its
# resolution (built-in, manifests, inline) and the checks of joint lists from grasp::wire.
add_library(grasp_render STATIC render.cc)
target_include_directories(grasp_render PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(grasp_render PUBLIC grasp::core grasp::proto PRIVATE grasp::wire)
grasp_target_warnings(grasp_render)

# graspctl plan --format moveit: responses as moveit_msgs/msg/Grasp YAML (poses read as graspd reads them).
add_library(grasp_moveit STATIC moveit.cc)
target_include_directories(grasp_moveit PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(grasp_moveit PUBLIC grasp::proto PRIVATE grasp::wire)
grasp_target_warnings(grasp_moveit)

# graspplan.tools.v1: the messages graspctl stream and graspbench --json print as proto3 JSON.
add_library(grasp_tool_output STATIC graspplan/tools/v1/tool_output.proto)
target_link_libraries(grasp_tool_output PUBLIC grasp::proto)
target_include_directories(grasp_tool_output PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET grasp_tool_output LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/proto PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})

add_executable(graspctl graspctl.cc)
target_link_libraries(graspctl PRIVATE grasp::client grasp_render grasp_moveit grasp::wire grasp_tool_output CLI11::CLI11)
grasp_target_warnings(graspctl)
target_compile_definitions(graspctl PRIVATE GRASPPLAN_VERSION="${PROJECT_VERSION}")

add_executable(graspbench graspbench.cc)
target_link_libraries(graspbench PRIVATE grasp::client grasp_tool_output CLI11::CLI11)
grasp_target_warnings(graspbench)
target_compile_definitions(graspbench PRIVATE GRASPPLAN_VERSION="${PROJECT_VERSION}")

# Installed: graspplan::client (its header in include/graspplan), graspctl and graspbench.
set_target_properties(grasp_client PROPERTIES EXPORT_NAME client)
install(TARGETS grasp_client EXPORT graspplanTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES grasp_client.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/graspplan)
install(TARGETS graspctl graspbench RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
