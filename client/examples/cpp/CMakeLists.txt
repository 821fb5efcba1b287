# A C++ client of graspd built against an installed graspplan (cmake --install):
#   cmake -S client/examples/cpp -B build-example -DCMAKE_PREFIX_PATH=<install prefix>
#   cmake --build build-example && build-example/plan_and_check [HOST:PORT]
cmake_minimum_required(VERSION 3.22)
project(graspplan_example LANGUAGES CXX)

find_package(graspplan 0.1 REQUIRED)

add_executable(plan_and_check plan_and_check.cc)
target_link_libraries(plan_and_check PRIVATE graspplan::client graspplan::core)
