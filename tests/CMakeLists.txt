set(GRASP_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH
    "The shared read-only folder with the robot hand URDFs and recorded data (tests only)")

# The test-support library (tests/support), shared by every suite and the benchmarks. Its core
# layer, free of gRPC and protobuf like the core tests that use it: files, the recorded MediaPipe
# frames, scenarios, seeded random cases, generated hands, and (header only) the independent
# object check object_reference.h. manifest_hands.h (header only, needs grasp::wire and
# GRASP_TEST_DATA_DIR): the real hands from their manifests. The process layer is below.
add_library(grasp_test_support STATIC support/test_util.cc)
target_include_directories(grasp_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(grasp_test_support PUBLIC grasp::core)
target_compile_definitions(grasp_test_support PRIVATE GRASP_SHARED_DIR="${GRASP_SHARED_DIR}")
grasp_target_warnings(grasp_test_support)

# tests/run.sh runs ctest with one job per core. The in-process tests that only count what the code
# decides (core, hands, basin, fuzz replays and smokes, benchmark smokes) run side by side; every test
# that starts graspd or another process, listens on a port or watches how a server copes with load
# runs alone (RUN_SERIAL), so that it sees the machine it was written for (at most one core busy).
if(GRASP_BUILD_TESTS)
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # Core tests link the core and GoogleTest only: no gRPC, protobuf or Ipopt header reaches them.
  add_executable(core_tests
    core/body_distance_test.cc
    core/dexterity_test.cc
    core/evaluate_test.cc
    core/fcl_distance_test.cc
    core/grasp_problem_test.cc
    core/grasp_quality_test.cc
    core/hand_model_test.cc
    core/kinematics_test.cc
    core/landmarks_test.cc
    core/mapping_test.cc
    core/object_test.cc
    core/outcome_test.cc
    core/palm_region_test.cc
    core/paper_fit_test.cc
    core/planner_test.cc
    core/urdf_hostile_test.cc
    core/urdf_loader_test.cc
    core/validate_test.cc)
  # FCL (the collision library MoveIt uses) is the reference of the closed-form distances.
  find_package(fcl REQUIRED)
  target_link_libraries(core_tests PRIVATE grasp::core grasp_test_support GTest::gtest_main fcl)
  target_compile_definitions(core_tests PRIVATE GRASP_SHARED_DIR="${GRASP_SHARED_DIR}")
  # White-box tests of the NLP read the core's private headers (no solver header among them).
  target_include_directories(core_tests PRIVATE ${PROJECT_SOURCE_DIR}/core/src)
  grasp_target_warnings(core_tests)
  gtest_discover_tests(core_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

  # Checks of the sources themselves, nothing built: the core's layers (core_includes_test.cmake:
  # nothing planner.h builds on, no private header of the core, no back end refers back to
  # grasp/planner.h) and the READMEs (readme_paths_test.py: every file they name exists).
  add_test(NAME layers_core_includes_no_planner
    COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/core_includes_test.cmake)
  add_test(NAME readme_paths COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/readme_paths_test.py ${PROJECT_SOURCE_DIR})
endif()

# Integration tests: a real graspd on loopback, the C++ client, graspctl and a Python client.
if(GRASP_BUILD_TESTS AND GRASP_BUILD_SERVICE)
  # The test-support library's process layer: a real graspd on loopback, one-shot commands, /proc,
  # HTTP and metrics scrapes, the shared paper request.
  add_library(grasp_test_process STATIC support/process.cc)
  target_link_libraries(grasp_test_process PUBLIC grasp_test_support grasp::proto GTest::gtest)
  target_compile_definitions(grasp_test_process PRIVATE
    GRASPD_PATH="$<TARGET_FILE:graspd>" GRASP_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
    GRASP_SHARED_DIR="${GRASP_SHARED_DIR}")
  add_dependencies(grasp_test_process graspd)
  grasp_target_warnings(grasp_test_process)

  # The reference the answers are checked against (support/urdf_reference.h): the URDF read with
  # urdfdom, its chains and forward kinematics KDL's (Debian's liborocos-kdl-dev), no core code.
  find_package(orocos_kdl REQUIRED)
  add_library(grasp_urdf_reference STATIC support/urdf_reference.cc)
  target_include_directories(grasp_urdf_reference PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support ${orocos_kdl_INCLUDE_DIRS})
  target_link_libraries(grasp_urdf_reference PUBLIC Eigen3::Eigen PRIVATE grasp::wire PkgConfig::URDFDOM ${orocos_kdl_LIBRARIES})
  grasp_target_warnings(grasp_urdf_reference)

  add_executable(server_tests server/server_test.cc server/reliability_test.cc server/scale_test.cc)
  target_link_libraries(server_tests PRIVATE grasp::client grasp::core grasp::wire grasp_reflection_proto grasp_tool_output grasp_test_process grasp_urdf_reference
                                             GTest::gtest_main)
  target_compile_definitions(server_tests PRIVATE
    GRASPD_PATH="$<TARGET_FILE:graspd>" GRASPCTL_PATH="$<TARGET_FILE:graspctl>"
    GRASPBENCH_PATH="$<TARGET_FILE:graspbench>" GRASPPLAN_VERSION="${PROJECT_VERSION}"
    GRASP_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data" GRASP_SHARED_DIR="${GRASP_SHARED_DIR}"
    GRASP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(server_tests graspd graspctl graspbench)
  grasp_target_warnings(server_tests)
  gtest_discover_tests(server_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE
                       TEST_FILTER "-Soak.*")
  # The overload soak test (server/reliability_test.cc) is not one of the discovered tests: it is
  # skipped unless GRASP_SOAK=1 and runs only as the test below, with the label "soak" (ctest -L
  # soak; -LE soak leaves it out); GRASP_SOAK_SECONDS sets its overload time (default 120 s; beyond
  # ~25 min raise the timeout with ctest --timeout).
  add_test(NAME soak_overload COMMAND server_tests --gtest_filter=Soak.OverloadAtTwiceCapacity)
  set_tests_properties(soak_overload PROPERTIES LABELS soak TIMEOUT 1800 ENVIRONMENT GRASP_SOAK=1 RUN_SERIAL TRUE)

  # The server library in process: the inline-hand cache, the connection gate, the solve queue and
  # a stream's frame mailbox.
  add_executable(server_unit_tests server/hand_registry_test.cc server/connection_gate_test.cc server/solve_queue_test.cc
                                 server/frame_mailbox_test.cc)
  target_link_libraries(server_unit_tests PRIVATE grasp::server GTest::gtest_main)
  grasp_target_warnings(server_unit_tests)
  gtest_discover_tests(server_unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 RUN_SERIAL TRUE)

  # grasp::wire in process: what the landmarks and the finger map fill into a request.
  add_executable(wire_tests wire/landmark_inputs_test.cc wire/validation_test.cc)
  target_link_libraries(wire_tests PRIVATE grasp::wire grasp_test_support GTest::gtest_main)
  grasp_target_warnings(wire_tests)
  gtest_discover_tests(wire_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

  # The six real hands from their manifests (parsed like graspd does, hence the server library), and
  # the planner's optimum against the raw problem solved by NLopt on the URDF reference
  # (hands/reference_optimum_test.cc).
  add_executable(hands_tests hands/real_hands_test.cc hands/reference_optimum_test.cc)
  target_link_libraries(hands_tests PRIVATE grasp::wire grasp_test_support grasp_urdf_reference PkgConfig::NLOPT
                                            fcl GTest::gtest_main)
  target_compile_definitions(hands_tests PRIVATE GRASP_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  grasp_target_warnings(hands_tests)
  gtest_discover_tests(hands_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)

  # The default search against an independent reference (64 SLSQP starts) on eleven hands.
  add_executable(basin_tests hands/best_basin_test.cc)
  target_link_libraries(basin_tests PRIVATE grasp::wire grasp_test_support GTest::gtest_main)
  target_compile_definitions(basin_tests PRIVATE GRASP_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  grasp_target_warnings(basin_tests)
  gtest_discover_tests(basin_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)

  # The certificate's bound against every posture the test can find, on eleven hands (fixed and
  # free orientation); GRASP_CERTIFY_FULL=1 for the full run (README).
  add_executable(certified_tests hands/certified_test.cc)
  target_link_libraries(certified_tests PRIVATE grasp::wire grasp_test_support GTest::gtest_main)
  target_compile_definitions(certified_tests PRIVATE GRASP_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  grasp_target_warnings(certified_tests)
  gtest_discover_tests(certified_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)

  add_test(NAME python_client
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/python_client_test.py
            $<TARGET_FILE:graspd> $<TARGET_FILE:graspctl> ${GRASP_PYTHON_STUBS_DIR}
            ${CMAKE_CURRENT_SOURCE_DIR}/data/paper_sphere.request.json)
  set_tests_properties(python_client PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)

  # The Python client package (server/python_package_test.py): client/python pip-installed offline
  # into a fresh venv (--system-site-packages, --no-index), its wheel and sdist, then
  # graspplan_client against a real graspd (plaintext, and TLS with a bearer token).
  add_test(NAME python_package
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/python_package_test.py
            $<TARGET_FILE:graspd> ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/data/paper_sphere.request.json)
  set_tests_properties(python_package PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)

  # graspctl stream from a live source (server/stream_stdin_test.py): JSON lines on a pipe, each
  # answered while standard input stays open; the summary pure JSON; malformed lines, idle sources.
  add_test(NAME graspctl_stream_stdin
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/stream_stdin_test.py
            $<TARGET_FILE:graspd> $<TARGET_FILE:graspctl> ${GRASP_SHARED_DIR}/data/mediapipe/asl_hand_3d.full.json)
  set_tests_properties(graspctl_stream_stdin PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)

  # graspd against hostile clients (server/hostile_test.py): raw HTTP/2 frames and gRPC messages
  # written by hand (Debian's python3-h2 family), then checks that graspd lives, answers and gives its
  # memory back. Under a sanitizer its memory figures mean nothing (shadow memory, quarantine): they
  # are printed, not checked; everything else is.
  add_test(NAME hostile_clients
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/hostile_test.py
            $<TARGET_FILE:graspd> ${GRASP_PYTHON_STUBS_DIR}
            ${CMAKE_CURRENT_SOURCE_DIR}/data/paper_sphere.request.json
            ${PROJECT_SOURCE_DIR}/deploy/k8s/hands/tri3.urdf)
  set_tests_properties(hostile_clients PROPERTIES TIMEOUT 1500 RUN_SERIAL TRUE)
  if(GRASP_SANITIZE)
    set_tests_properties(hostile_clients PROPERTIES ENVIRONMENT GRASP_HOSTILE_NO_MEMORY_CHECKS=1)
  endif()

  # graspctl plan --format moveit (server/moveit_test.py): the ROS 2 YAML of moveit_msgs/msg/Grasp
  # read back with PyYAML (python3-yaml) and compared with the JSON response, on bh3, the Barrett
  # hand's manifest (coupled joints) and an inline description.
  add_test(NAME moveit_yaml
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/moveit_test.py
            $<TARGET_FILE:graspd> $<TARGET_FILE:graspctl> ${CMAKE_CURRENT_SOURCE_DIR}/data/hands
            ${CMAKE_CURRENT_SOURCE_DIR}/data/paper_sphere.request.json)
  set_tests_properties(moveit_yaml PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)

  # The proto against buf's STANDARD lint rules (proto/buf.yaml; buf from npm: deploy/install-deps.sh
  # --lint, which tests/run.sh runs for the plain stage). Lint does not depend on the build: plain
  # stage only.
  if(NOT GRASP_SANITIZE AND NOT GRASP_BUILD_FUZZERS)
    find_program(BUF_PROGRAM buf)
    if(BUF_PROGRAM)
      add_test(NAME buf_lint COMMAND ${BUF_PROGRAM} lint WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/proto)
      # The tools' output messages (client/graspplan/tools/v1), which import the contract: linted
      # with the same rules in one workspace of both folders.
      add_test(NAME buf_lint_tools WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} COMMAND ${BUF_PROGRAM} lint --config
        [=[{"version":"v2","modules":[{"path":"proto","excludes":["proto/grpc"]},{"path":"client"}],"lint":{"use":["STANDARD"]}}]=])
    else()
      foreach(t buf_lint buf_lint_tools)
        add_test(NAME ${t} COMMAND ${CMAKE_COMMAND} -E echo "buf not found: run deploy/install-deps.sh --lint")
        set_tests_properties(${t} PROPERTIES WILL_FAIL TRUE)
      endforeach()
    endif()
  endif()

  # The layers (layers_test.cmake): no client program or core/hands test links the server library.
  add_test(NAME layers_client_links_no_server
    COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/layers_test.cmake)

  # The client examples (server/examples_test.py): the Python one on the generated stubs, with a
  # stream of recorded MediaPipe frames; the C++ one built with find_package(graspplan) against
  # this build installed into a fresh prefix (not under a sanitizer: the installed libraries would
  # need the example built with the same runtime).
  add_test(NAME example_python
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/examples_test.py python
            $<TARGET_FILE:graspd> ${PROJECT_SOURCE_DIR} ${GRASP_PYTHON_STUBS_DIR}
            ${GRASP_SHARED_DIR}/data/mediapipe/asl_hand_3d.full.json)
  set_tests_properties(example_python PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)
  if(NOT GRASP_SANITIZE AND NOT GRASP_BUILD_FUZZERS)
    add_test(NAME example_cpp_installed
      COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/examples_test.py cpp
              ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/example-install)
    set_tests_properties(example_cpp_installed PROPERTIES TIMEOUT 1200 RUN_SERIAL TRUE)
  endif()

  # graspctl render on a real answer (server/render_test.py): the paper scenario's picture, bad
  # inputs, and the PNG (rsvg-convert, from librsvg2-bin, which deploy/install-deps.sh installs;
  # skipped without it or chromium).
  foreach(mode paper bad png)
    add_test(NAME render_${mode}
      COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/render_test.py ${mode}
              $<TARGET_FILE:graspd> $<TARGET_FILE:graspctl>
              ${CMAKE_CURRENT_SOURCE_DIR}/data/paper_sphere_object.request.json ${CMAKE_CURRENT_SOURCE_DIR}/data/hands)
    set_tests_properties(render_${mode} PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
  endforeach()
endif()

if(GRASP_BUILD_BENCHMARKS AND GRASP_BUILD_SERVICE)
  add_subdirectory(bench)
endif()

# Fuzz targets: with GRASP_BUILD_FUZZERS (Clang) real libFuzzer binaries and a smoke run of each;
# otherwise the same targets replay their committed corpus as an ordinary test.
add_subdirectory(fuzz)

# The container image and the Kubernetes manifests (deploy/).
if(GRASP_BUILD_TESTS AND GRASP_BUILD_SERVICE)
  add_subdirectory(deploy)
endif()
