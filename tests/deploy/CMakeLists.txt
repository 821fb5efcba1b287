# Deployment tests: the container image and the Kubernetes manifests (each skips, exit 77, where
# its tool is missing; tests/run.sh counts such a skip as a failure unless GRASP_ALLOWED_SKIPS
# names the test).
include(${CMAKE_CURRENT_SOURCE_DIR}/image.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/k8s.cmake)
