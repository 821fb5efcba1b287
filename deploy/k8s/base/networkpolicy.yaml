# Who may reach graspd's pods: anyone its gRPC port (clients; the Services' own reach is set by
# where they are exposed), only Prometheus the metrics port (server/README.md: the metrics are for
# the scraper). The scraper is a pod labelled app.kubernetes.io/name=prometheus in any namespace
# (what the Prometheus Operator and the prometheus-community chart label theirs); change the
# selector in an overlay for another. Kubelet's own probes (gRPC, and TCP for the TLS component's
# exec probes' port) come from the node, which NetworkPolicy implementations let through.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: graspd
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: graspd
      app.kubernetes.io/component: server
  policyTypes:
    - Ingress
  ingress:
    - ports:
        - port: grpc
          protocol: TCP
    - from:
        - namespaceSelector: {}
          podSelector:
            matchLabels:
              app.kubernetes.io/name: prometheus
      ports:
        - port: metrics
          protocol: TCP
