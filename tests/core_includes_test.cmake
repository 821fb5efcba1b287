# The core's own layering: planner.h is the planner's public API, and nothing it builds on refers
# back to it. The back ends, the NLP and the search (every header and source under core/src but the
# planner's own and those of the features built on the planner) and every public header planner.h
# includes, directly or not, with its source, take what they share with it from the leaf headers
# (grasp/plan_types.h, grasp/palm_constraints.h, grasp/status.h). Only planner.cc and the features
# above the planner (a public header that includes planner.h, e.g. grasp/validate.h, and its source)
# include it.
#   cmake -DSOURCE_DIR=<repository> -P tests/core_includes_test.cmake
cmake_minimum_required(VERSION 3.18)
file(GLOB_RECURSE files RELATIVE ${SOURCE_DIR}
     ${SOURCE_DIR}/core/src/*.h ${SOURCE_DIR}/core/src/*.cc ${SOURCE_DIR}/core/include/*.h)
list(LENGTH files count)
if(count LESS 10)
  message(FATAL_ERROR "only ${count} core files under ${SOURCE_DIR}: is SOURCE_DIR the repository?")
endif()
set(include_regex "^[ \t]*#[ \t]*include[ \t]*[\"<]grasp/([a-z_]+)\\.h[\">]")

# The public headers planner.h builds on: the closure of its grasp/ includes.
set(below "")
set(todo planner)
while(todo)
  list(POP_FRONT todo name)
  file(STRINGS ${SOURCE_DIR}/core/include/grasp/${name}.h lines REGEX "${include_regex}")
  foreach(line IN LISTS lines)
    string(REGEX REPLACE "${include_regex}.*" "\\1" included "${line}")
    if(NOT included IN_LIST below AND NOT included STREQUAL "planner")
      list(APPEND below ${included})
      list(APPEND todo ${included})
    endif()
  endforeach()
endwhile()
list(LENGTH below below_count)
if(below_count LESS 5)
  message(FATAL_ERROR "planner.h builds on only ${below_count} headers (${below}): is the include pattern right?")
endif()

set(failed FALSE)
set(above "")
foreach(f IN LISTS files)
  if(f STREQUAL "core/src/planner.cc" OR f STREQUAL "core/include/grasp/planner.h")
    continue()
  endif()
  file(STRINGS ${SOURCE_DIR}/${f} includes REGEX "^[ \t]*#[ \t]*include[ \t]*[\"<]grasp/planner\\.h[\">]")
  if(NOT includes)
    continue()
  endif()
  get_filename_component(stem ${f} NAME_WE)
  if(f MATCHES "^core/src/.*\\.h$")
    message("FAIL ${f}: a private header of the core includes grasp/planner.h")
    set(failed TRUE)
  elseif(stem IN_LIST below)
    message("FAIL ${f}: planner.h builds on grasp/${stem}.h, which must not refer back to it")
    set(failed TRUE)
  elseif(f MATCHES "^core/src/" AND NOT EXISTS ${SOURCE_DIR}/core/include/grasp/${stem}.h)
    message("FAIL ${f}: a back end or part of the search includes grasp/planner.h (take the shared names "
            "from grasp/plan_types.h)")
    set(failed TRUE)
  else()
    list(APPEND above ${f})
  endif()
endforeach()
if(failed)
  message(FATAL_ERROR "the core refers back to grasp/planner.h")
endif()
message("ok   ${count} core files; planner.h builds on ${below_count} headers, none of which refers back; "
        "above the planner: ${above}")
