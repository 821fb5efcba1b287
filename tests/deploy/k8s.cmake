# deploy/k8s (kustomize): renders the base and the TLS overlay with `kubectl kustomize`, checks the
# objects, and runs this build's graspd with the Deployment's own arguments on the rendered hands
# ConfigMap (and, for TLS, the Secrets and the exec probes). Skipped (exit code 77) where kubectl
# is missing. Only in the plain build, like deploy_image: the manifests do not change with the
# sanitizers, and graspd's start-up is tested under them elsewhere.
if(NOT GRASP_SANITIZE AND NOT GRASP_BUILD_FUZZERS)
  add_test(NAME deploy_k8s
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/k8s_test.py
            $<TARGET_FILE:graspd> $<TARGET_FILE:graspctl>)
  set_tests_properties(deploy_k8s PROPERTIES
    LABELS deploy TIMEOUT 180 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
endif()
