# The container image (deploy/Dockerfile, deploy/build-image.sh) end to end: built with podman,
# graspd run from its root as its non-root user, probed from outside with this build's graspctl.
# Skipped (exit code 77) where podman is missing or not run as root. Only in the plain build: a
# sanitizer build would rebuild the same image and test the same Release binaries again.
if(NOT GRASP_SANITIZE AND NOT GRASP_BUILD_FUZZERS)
  add_test(NAME deploy_image
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/image_test.sh
            --graspctl $<TARGET_FILE:graspctl>
            --source ${PROJECT_SOURCE_DIR}
            --shared ${GRASP_SHARED_DIR})
  set_tests_properties(deploy_image PROPERTIES
    LABELS image TIMEOUT 3600 RUN_SERIAL TRUE SKIP_RETURN_CODE 77)
endif()
