# The core's own layering: planner.h is the planner's public API, and only its implementation
# (core/src/planner.cc) includes it. The back ends, the NLP, the search and the other public headers
# take what they share with it from the leaf headers (grasp/plan_types.h, grasp/palm_constraints.h,
# grasp/status.h), so none of them depends on the whole planner.
#   cmake -DSOURCE_DIR=<repository> -P tests/core_includes_test.cmake
file(GLOB_RECURSE files RELATIVE ${SOURCE_DIR}
     ${SOURCE_DIR}/core/src/*.h ${SOURCE_DIR}/core/src/*.cc ${SOURCE_DIR}/core/include/*.h)
list(LENGTH files count)
if(count LESS 10)
  message(FATAL_ERROR "only ${count} core files under ${SOURCE_DIR}: is SOURCE_DIR the repository?")
endif()
set(failed FALSE)
foreach(f IN LISTS files)
  if(f STREQUAL "core/src/planner.cc" OR f STREQUAL "core/include/grasp/planner.h")
    continue()
  endif()
  file(STRINGS ${SOURCE_DIR}/${f} includes REGEX "^[ \t]*#[ \t]*include[ \t]*[\"<]grasp/planner\\.h[\">]")
  if(includes)
    message("FAIL ${f}: includes grasp/planner.h (take the shared names from grasp/plan_types.h)")
    set(failed TRUE)
  endif()
endforeach()
if(failed)
  message(FATAL_ERROR "a core file other than planner.cc includes grasp/planner.h")
endif()
message("ok   ${count} core files: only core/src/planner.cc includes grasp/planner.h")
