cmake_minimum_required(VERSION 3.22)
project(graspplan VERSION 0.1.0 DESCRIPTION "Grasp planning for multi-fingered robot hands"
        LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GRASP_BUILD_TESTS "Build the GoogleTest suites" ON)
option(GRASP_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ON)
option(GRASP_BUILD_SERVICE "Build the gRPC service (proto, graspd, graspctl)" ON)

# Per-target warnings: applied with grasp_target_warnings(<target>), never globally.
function(grasp_target_warnings target)
  target_compile_options(${target} PRIVATE
    $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
      -Wold-style-cast -Woverloaded-virtual>)
endfunction()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
pkg_check_modules(NLOPT REQUIRED IMPORTED_TARGET nlopt)
pkg_check_modules(URDFDOM REQUIRED IMPORTED_TARGET urdfdom)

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

if(GRASP_BUILD_TESTS OR GRASP_BUILD_BENCHMARKS)
  enable_testing()
  add_subdirectory(tests)
endif()
