cmake_minimum_required(VERSION 3.22)
project(graspplan VERSION 0.1.0 DESCRIPTION "Grasp planning for multi-fingered robot hands"
        LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GRASP_BUILD_TESTS "Build the GoogleTest suites" ON)
option(GRASP_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ON)
option(GRASP_BUILD_SERVICE "Build the gRPC service (proto, graspd, graspctl)" ON)
option(GRASP_BUILD_FUZZERS "Build the libFuzzer targets (needs Clang; tests/fuzz)" OFF)
set(GRASP_SANITIZE "" CACHE STRING
    "Sanitizers for every target, e.g. \"address;undefined\" or \"thread\" (empty: none)")

# Sanitizers apply to every target of the build (the system libraries stay uninstrumented).
# Any report ends the process with an error, so a test that triggers one fails.
if(GRASP_SANITIZE)
  list(JOIN GRASP_SANITIZE "," grasp_sanitizers)
  add_compile_options(-fsanitize=${grasp_sanitizers} -fno-omit-frame-pointer -fno-sanitize-recover=all -g)
  add_link_options(-fsanitize=${grasp_sanitizers})
endif()
if(GRASP_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "GRASP_BUILD_FUZZERS needs Clang (libFuzzer), e.g. -DCMAKE_CXX_COMPILER=clang++-14")
  endif()
  # Coverage instrumentation for everything; only the fuzz targets link libFuzzer's main.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# Per-target warnings: applied with grasp_target_warnings(<target>), never globally.
function(grasp_target_warnings target)
  target_compile_options(${target} PRIVATE
    $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
      -Wold-style-cast -Woverloaded-virtual>)
endfunction()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
pkg_check_modules(NLOPT REQUIRED IMPORTED_TARGET nlopt)
pkg_check_modules(URDFDOM REQUIRED IMPORTED_TARGET urdfdom)
find_package(Qhull CONFIG REQUIRED)  # the grasp wrench space's convex hull (reentrant libqhull_r)

add_subdirectory(core)

if(GRASP_BUILD_SERVICE)
  find_package(Protobuf REQUIRED)
  find_package(gRPC CONFIG REQUIRED)
  find_package(spdlog REQUIRED)
  find_package(CLI11 CONFIG REQUIRED)
  add_subdirectory(proto)
  add_subdirectory(client)
  add_subdirectory(server)
endif()

# cmake --install: graspd, graspctl, graspbench, the libraries graspplan::core, graspplan::proto
# and graspplan::client with their headers, the .proto files, and this package's CMake files, so
# that a client finds it with find_package(graspplan). The libraries are static: their private
# dependencies (Ipopt, NLopt, urdfdom, qhull) are found again by graspplanConfig.cmake.
if(GRASP_BUILD_SERVICE)
  set(config_dir ${CMAKE_INSTALL_LIBDIR}/cmake/graspplan)
  install(EXPORT graspplanTargets NAMESPACE graspplan:: DESTINATION ${config_dir})
  file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/graspplanConfig.cmake.in CONTENT [[
@PACKAGE_INIT@
include(CMakeFindDependencyMacro)
find_dependency(Eigen3 3.4 NO_MODULE)
find_dependency(PkgConfig)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
pkg_check_modules(NLOPT REQUIRED IMPORTED_TARGET nlopt)
pkg_check_modules(URDFDOM REQUIRED IMPORTED_TARGET urdfdom)
find_dependency(Qhull CONFIG)
find_dependency(Protobuf)
find_dependency(gRPC CONFIG)
include("${CMAKE_CURRENT_LIST_DIR}/graspplanTargets.cmake")
check_required_components(graspplan)
]] @ONLY)
  configure_package_config_file(${CMAKE_CURRENT_BINARY_DIR}/graspplanConfig.cmake.in
    ${CMAKE_CURRENT_BINARY_DIR}/graspplanConfig.cmake INSTALL_DESTINATION ${config_dir})
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/graspplanConfigVersion.cmake
    COMPATIBILITY SameMinorVersion)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/graspplanConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/graspplanConfigVersion.cmake
          DESTINATION ${config_dir})
endif()

if(GRASP_BUILD_TESTS OR GRASP_BUILD_BENCHMARKS)
  enable_testing()
  add_subdirectory(tests)
endif()
