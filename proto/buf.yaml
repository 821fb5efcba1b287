# buf lint (https://buf.build, from npm: @bufbuild/buf; deploy/install-deps.sh installs it) with the
# STANDARD rules, run by the test buf_lint. The two exceptions are comments at the RPCs they concern
# (grasp_planner.proto), each with its reason.
version: v2
modules:
  - path: .
    # The standard gRPC health and reflection protocols, kept exactly as published.
    excludes:
      - grpc
lint:
  use:
    - STANDARD
breaking:
  use:
    - FILE
