# Fuzz targets (tests/fuzz/README.md):
#   requests_fuzzer  bytes → PlanGraspRequest / EvaluateDexterityRequest → GraspPlannerService
#   urdf_fuzzer      bytes → manifest line + URDF text → grasp::LoadHand
#   metadata_fuzzer  bytes → an x-request-id and logged client text → request_log.h
# With GRASP_BUILD_FUZZERS (Clang): libFuzzer binaries and a ~20 s smoke run of each on a copy of
# the committed corpus (fuzz_smoke_*). Otherwise: the same targets linked with replay_main.cc run
# every committed corpus file once (fuzz_replay_*).
if(NOT (GRASP_BUILD_TESTS AND GRASP_BUILD_SERVICE))
  return()
endif()

set(GRASP_FUZZ_CORPUS_DIR ${CMAKE_CURRENT_SOURCE_DIR}/corpus)
set(GRASP_FUZZ_SMOKE_SECONDS 20 CACHE STRING "Length of each fuzz_smoke_* test run (s)")

# The seed generator (tests/fuzz/make_corpus.sh builds it on demand; no test needs it).
add_executable(fuzz_make_corpus EXCLUDE_FROM_ALL make_corpus.cc)
target_link_libraries(fuzz_make_corpus PRIVATE grasp::proto)
target_compile_features(fuzz_make_corpus PRIVATE cxx_std_17)
grasp_target_warnings(fuzz_make_corpus)

set(requests_libs grasp::server grasp::core)
set(urdf_libs grasp::core)
set(metadata_libs grasp::server)

foreach(name requests urdf metadata)
  if(GRASP_BUILD_FUZZERS)
    set(exe ${name}_fuzzer)
    add_executable(${exe} ${name}_fuzzer.cc)
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer)
  else()
    set(exe ${name}_fuzzer_replay)
    add_executable(${exe} ${name}_fuzzer.cc replay_main.cc)
  endif()
  target_link_libraries(${exe} PRIVATE ${${name}_libs})
  grasp_target_warnings(${exe})

  if(GRASP_BUILD_FUZZERS)
    # A fresh copy of the corpus in the build tree each run: the fuzzer adds to it, the source
    # tree stays as committed. Crash, leak and timeout files land next to it.
    add_test(NAME fuzz_smoke_${name}
      COMMAND ${CMAKE_COMMAND}
        -DFUZZER=$<TARGET_FILE:${exe}>
        -DSEED_CORPUS=${GRASP_FUZZ_CORPUS_DIR}/${name}
        -DDICT=${CMAKE_CURRENT_SOURCE_DIR}/${name}.dict
        -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/smoke_${name}
        -DSECONDS=${GRASP_FUZZ_SMOKE_SECONDS}
        -P ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_smoke.cmake)
    set_tests_properties(fuzz_smoke_${name} PROPERTIES TIMEOUT 300 LABELS fuzz)
  else()
    add_test(NAME fuzz_replay_${name} COMMAND ${exe} ${GRASP_FUZZ_CORPUS_DIR}/${name})
    set_tests_properties(fuzz_replay_${name} PROPERTIES TIMEOUT 300 LABELS fuzz)
  endif()
endforeach()
