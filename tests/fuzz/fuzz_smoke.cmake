# One short libFuzzer run on a fresh copy of a seed corpus (the fuzz_smoke_* tests).
# cmake -DFUZZER=<exe> -DSEED_CORPUS=<dir> -DDICT=<file> -DWORK_DIR=<dir> -DSECONDS=<n> -P fuzz_smoke.cmake
foreach(v FUZZER SEED_CORPUS DICT WORK_DIR SECONDS)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "fuzz_smoke.cmake: -D${v}=... missing")
  endif()
endforeach()
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR}/artifacts)
file(COPY ${SEED_CORPUS}/ DESTINATION ${WORK_DIR}/corpus)
execute_process(
  COMMAND ${FUZZER} -max_total_time=${SECONDS} -timeout=10 -rss_limit_mb=2048 -max_len=8192
          -dict=${DICT} -print_final_stats=1 -artifact_prefix=${WORK_DIR}/artifacts/
          ${WORK_DIR}/corpus
  WORKING_DIRECTORY ${WORK_DIR}
  RESULT_VARIABLE rc)
file(GLOB artifacts ${WORK_DIR}/artifacts/*)
if(NOT rc EQUAL 0 OR artifacts)
  message(FATAL_ERROR "fuzz smoke run failed (exit ${rc}); artifacts: ${artifacts}")
endif()
