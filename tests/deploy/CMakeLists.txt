# Deployment tests: the container image (where podman exists) and the Kubernetes manifests.
include(${CMAKE_CURRENT_SOURCE_DIR}/image.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/k8s.cmake OPTIONAL)
