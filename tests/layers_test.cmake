# The layers: no client program (graspctl, graspbench) and no test of the core or the hands links
# graspd's server library; they share the contract's conversions, checks and hand loading through
# grasp::wire (proto/). Reads the link lines CMake's Makefile generator writes (link.txt), the
# generator tests/run.sh uses.
#   cmake -DBUILD_DIR=<build> -P tests/layers_test.cmake
set(targets client/CMakeFiles/graspctl.dir client/CMakeFiles/graspbench.dir tests/CMakeFiles/core_tests.dir
            tests/CMakeFiles/hands_tests.dir tests/CMakeFiles/basin_tests.dir)
set(failed FALSE)
foreach(t IN LISTS targets)
  set(file ${BUILD_DIR}/${t}/link.txt)
  if(NOT EXISTS ${file})
    message(FATAL_ERROR "no ${file}: this check reads the Makefile generator's link lines")
  endif()
  file(READ ${file} line)
  if(line MATCHES "libgrasp_server\\.a")
    message("FAIL ${t}: links graspd's server library (libgrasp_server.a)")
    set(failed TRUE)
  else()
    message("ok   ${t}: no server library in its link line")
  endif()
endforeach()
file(READ ${BUILD_DIR}/client/CMakeFiles/graspctl.dir/link.txt line)
if(NOT line MATCHES "libgrasp_wire\\.a")
  message("FAIL graspctl does not link grasp::wire: the check above may be reading the wrong files")
  set(failed TRUE)
endif()
if(failed)
  message(FATAL_ERROR "a layer links what it must not")
endif()
