find_package(benchmark REQUIRED)
add_executable(graspplan_bench core_bench.cc)
target_link_libraries(graspplan_bench PRIVATE grasp::core grasp::wire grasp_test_support benchmark::benchmark)
target_compile_definitions(graspplan_bench PRIVATE GRASP_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
grasp_target_warnings(graspplan_bench)

# The benchmarks must keep running: a short smoke run belongs to the test suite (figures come
# from the full command in the README, never from this run).
add_test(NAME bench_smoke COMMAND graspplan_bench --benchmark_min_time=0.01 --benchmark_filter=bh3/.*/paper|FingerKinematics|GraspQuality/3contacts)
set_tests_properties(bench_smoke PROPERTIES TIMEOUT 300)

# One finger's IK against KDL's (Debian's liborocos-kdl-dev, which deploy/install-deps.sh installs).
find_package(orocos_kdl REQUIRED)
add_executable(graspplan_ik_bench ik_bench.cc)
target_include_directories(graspplan_ik_bench PRIVATE ${orocos_kdl_INCLUDE_DIRS})
target_link_libraries(graspplan_ik_bench PRIVATE grasp::core grasp::wire grasp_test_support benchmark::benchmark
                                                 ${orocos_kdl_LIBRARIES})
target_compile_definitions(graspplan_ik_bench PRIVATE GRASP_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
grasp_target_warnings(graspplan_ik_bench)
add_test(NAME ik_bench_smoke COMMAND graspplan_ik_bench --benchmark_min_time=0.01)
set_tests_properties(ik_bench_smoke PROPERTIES TIMEOUT 300)

# Every answer of a fixed set of requests to the bit (tests/bench/compare_answers.sh compares two
# builds with it); its smoke run keeps it building and running.
add_executable(graspplan_answer_digest answer_digest.cc)
target_link_libraries(graspplan_answer_digest PRIVATE grasp::core grasp::wire grasp_test_support)
target_compile_definitions(graspplan_answer_digest PRIVATE GRASP_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
grasp_target_warnings(graspplan_answer_digest)
