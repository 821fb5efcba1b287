# A target's .proto sources: C++ messages and gRPC stubs, generated into this binary directory.
function(grasp_generate_cpp_and_grpc target)
  protobuf_generate(TARGET ${target} LANGUAGE cpp
    IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
  protobuf_generate(TARGET ${target} LANGUAGE grpc
    GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
    PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
    IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
endfunction()

# grasp::proto: the graspplan.v1 contract and the standard health protocol, C++ messages and gRPC stubs;
# the names of gRPC status codes.
add_library(grasp_proto STATIC
  graspplan/v1/grasp_planner.proto
  grpc/health/v1/health.proto
  status_code_name.cc)
add_library(grasp::proto ALIAS grasp_proto)
target_link_libraries(grasp_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
# Installed, every header is under include/graspplan (see the install rules below): the contract's
# as graspplan/v1/..., the health protocol's and status_code_name.h inside it.
target_include_directories(grasp_proto PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}>
                           $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/graspplan>)
set_target_properties(grasp_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
grasp_generate_cpp_and_grpc(grasp_proto)

# grasp::wire: the contract's messages and the core's types, one to the other (conversions), the
# checks of a request's fields (validation, INVALID_ARGUMENT naming the field), the hands by id or
# description (hand_registry: built-in, manifests of a hands directory, inline URDF with a cache)
# and the human hand from landmarks. What graspd, graspctl render and the tests share; no server
# code (handlers, logging, metrics) in it.
add_library(grasp_wire STATIC
  conversions.cc
  hand_registry.cc
  landmark_inputs.cc
  validation.cc)
add_library(grasp::wire ALIAS grasp_wire)
target_include_directories(grasp_wire PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# OpenSSL's libcrypto (already under gRPC) hashes inline hand descriptions for their cache.
find_package(OpenSSL REQUIRED)
target_link_libraries(grasp_wire PUBLIC grasp::core grasp::proto gRPC::grpc++ PRIVATE OpenSSL::Crypto)
grasp_target_warnings(grasp_wire)

# The server reflection protocol in C++, for graspd's own reflection service alone (kept out of
# grasp::proto: a client that links gRPC's reflection library would register its messages twice).
add_library(grasp_reflection_proto STATIC grpc/reflection/v1alpha/reflection.proto)
target_link_libraries(grasp_reflection_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(grasp_reflection_proto PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}>)
grasp_generate_cpp_and_grpc(grasp_reflection_proto)

# Python stubs for the independent Python client of the integration tests (grpcio), generated
# from the same files, plus the reflection protocol to list services.
set(GRASP_PYTHON_STUBS_DIR ${CMAKE_CURRENT_BINARY_DIR}/python CACHE INTERNAL "")
set(python_protos graspplan/v1/grasp_planner.proto grpc/health/v1/health.proto
                  grpc/reflection/v1alpha/reflection.proto)
set(python_outputs)
foreach(p IN LISTS python_protos)
  string(REGEX REPLACE "\\.proto$" "" stem ${p})
  list(APPEND python_outputs ${GRASP_PYTHON_STUBS_DIR}/${stem}_pb2.py ${GRASP_PYTHON_STUBS_DIR}/${stem}_pb2_grpc.py)
endforeach()
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(GRPC_PYTHON_PLUGIN)
  add_custom_command(
    OUTPUT ${python_outputs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${GRASP_PYTHON_STUBS_DIR}
    COMMAND protobuf::protoc -I ${CMAKE_CURRENT_SOURCE_DIR} --python_out=${GRASP_PYTHON_STUBS_DIR}
            --grpc_python_out=${GRASP_PYTHON_STUBS_DIR} --plugin=protoc-gen-grpc_python=${GRPC_PYTHON_PLUGIN}
            ${python_protos}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    DEPENDS ${python_protos}
    COMMENT "Generating Python stubs")
  add_custom_target(grasp_python_stubs ALL DEPENDS ${python_outputs})
endif()

# Installed as graspplan::proto: the generated C++ headers, the library, and the .proto files
# themselves (share/graspplan/proto) for clients in other languages.
set_target_properties(grasp_proto PROPERTIES EXPORT_NAME proto)
install(TARGETS grasp_proto EXPORT graspplanTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
# Headers under include/graspplan only (nothing at the top of include/, nothing in gRPC's own
# include/grpc): include/graspplan/v1/*.pb.h, include/graspplan/status_code_name.h,
# include/graspplan/grpc/health/v1/*.pb.h.
install(FILES status_code_name.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/graspplan)
install(DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/graspplan DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        FILES_MATCHING PATTERN "*.pb.h")
install(DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/grpc DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/graspplan
        FILES_MATCHING PATTERN "*.pb.h")
install(DIRECTORY graspplan grpc DESTINATION ${CMAKE_INSTALL_DATADIR}/graspplan/proto
        FILES_MATCHING PATTERN "*.proto")
