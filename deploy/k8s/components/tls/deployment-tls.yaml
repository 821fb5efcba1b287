# JSON patch (RFC 6902) on the base Deployment: appends graspd's TLS and token flags, mounts the two
# Secrets read-only and replaces the native gRPC probes with graspctl exec probes over TLS (why: see
# kustomization.yaml). Container 0 is graspd.
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-cert=/etc/graspd/tls/tls.crt
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-key=/etc/graspd/tls/tls.key
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --auth-tokens=/etc/graspd/auth/tokens
- op: add
  path: /spec/template/spec/volumes/-
  value:
    name: tls
    secret:
      secretName: graspd-tls
      defaultMode: 0440  # root:10001 (fsGroup), readable by graspd only
- op: add
  path: /spec/template/spec/volumes/-
  value:
    name: auth
    secret:
      secretName: graspd-auth
      defaultMode: 0440
- op: add
  path: /spec/template/spec/containers/0/volumeMounts/-
  value:
    name: tls
    mountPath: /etc/graspd/tls
    readOnly: true
- op: add
  path: /spec/template/spec/containers/0/volumeMounts/-
  value:
    name: auth
    mountPath: /etc/graspd/auth
    readOnly: true
# Same timings as the base probes; graspctl's own deadline (--timeout) is below timeoutSeconds so
# a slow answer is graspctl's failure (exit 3), not kubelet's timeout.
- op: replace
  path: /spec/template/spec/containers/0/startupProbe
  value:
    exec:
      command: ["graspctl", "--server=127.0.0.1:50051", "--tls-ca=/etc/graspd/tls/ca.crt",
                "--tls-server-name=graspd", "--timeout=1.5", "health"]
    periodSeconds: 1
    timeoutSeconds: 2
    failureThreshold: 30
- op: replace
  path: /spec/template/spec/containers/0/readinessProbe
  value:
    exec:
      command: ["graspctl", "--server=127.0.0.1:50051", "--tls-ca=/etc/graspd/tls/ca.crt",
                "--tls-server-name=graspd", "--timeout=1.5", "health"]
    periodSeconds: 5
    timeoutSeconds: 2
    failureThreshold: 2
    successThreshold: 1
- op: replace
  path: /spec/template/spec/containers/0/livenessProbe
  value:
    exec:
      command: ["graspctl", "--server=127.0.0.1:50051", "--tls-ca=/etc/graspd/tls/ca.crt",
                "--tls-server-name=graspd", "--timeout=2.5", "health"]
    periodSeconds: 10
    timeoutSeconds: 3
    failureThreshold: 3
