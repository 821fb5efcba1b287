set(GRASP_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH
    "The shared read-only folder with the robot hand URDFs and recorded data (tests only)")

if(GRASP_BUILD_TESTS)
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # Core tests link the core and GoogleTest only: no gRPC, protobuf or Ipopt header reaches them.
  add_executable(core_tests
    core/test_util.cc
    core/dexterity_test.cc
    core/hand_model_test.cc
    core/kinematics_test.cc
    core/mapping_test.cc
    core/planner_test.cc
    core/urdf_loader_test.cc)
  target_link_libraries(core_tests PRIVATE grasp::core GTest::gtest_main)
  target_compile_definitions(core_tests PRIVATE GRASP_SHARED_DIR="${GRASP_SHARED_DIR}")
  grasp_target_warnings(core_tests)
  gtest_discover_tests(core_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endif()

if(GRASP_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
