# Component: serve TLS and require bearer tokens. Include it from an overlay (see overlays/tls)
# that also provides two Secrets:
#   graspd-tls   keys tls.crt (server certificate chain, PEM), tls.key (its key), ca.crt (the CA
#                that signed tls.crt); the layout of a kubernetes.io/tls Secret, and what
#                cert-manager writes for a Certificate with secretName graspd-tls.
#   graspd-auth  key tokens: one bearer token per line (blank lines and # comments skipped).
# Made by the overlay's secretGenerator from files you create, or by hand:
#   kubectl create secret generic graspd-tls --from-file=tls.crt --from-file=tls.key --from-file=ca.crt
#   kubectl create secret generic graspd-auth --from-file=tokens=./tokens
# The server certificate must name the DNS names clients use (graspd, graspd-headless and their
# .NAMESPACE.svc[.cluster.local] forms); the probes below check it against "graspd".
# graspd reads certificates and tokens at start-up: after rotating a Secret, restart the pods
# (`kubectl rollout restart deployment/graspd`); a secretGenerator-made Secret does it by itself
# (new name hash, new rollout).
#
# Probes: kubelet's native gRPC probe speaks plaintext only and cannot verify or present
# certificates, and graspd with --tls-cert refuses plaintext connections, so the base's grpc
# probes would never succeed. A tcpSocket probe would pass but only sees an open port: it misses a
# wedged server and the NOT_SERVING of a draining one. So the probes become exec probes running
# graspctl (in the image beside graspd) over TLS against the pod's own port: a real
# grpc.health.v1 Check (service "", which graspd flips together with graspplan.v1.GraspPlannerService),
# with the server certificate verified. Health checks need no bearer token. Consequence: an
# expired or mismatched certificate fails the probes (restarts, no ready pods), which is what
# clients would see too. Each probe forks one short-lived graspctl (a few ms of CPU).
# Mutual TLS: add --tls-client-ca=/etc/graspd/tls/ca.crt to graspd's args and give graspctl a
# client certificate signed by that CA (--tls-cert/--tls-key, e.g. from a third Secret).
# The metrics port stays plaintext HTTP (Prometheus' scrape is unchanged).
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component

patches:
  - target:
      group: apps
      version: v1
      kind: Deployment
      name: graspd
    path: deployment-tls.yaml
