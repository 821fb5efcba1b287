# Three Services over the same pods: graspd and graspd-headless for gRPC clients, graspd-metrics
# (the metrics port only) for the scraper; the NetworkPolicy (networkpolicy.yaml) lets only the
# scraper reach that port.
#
# `graspd` (ClusterIP): the simple address, graspd:50051. kube-proxy balances connections, not
# calls, and a gRPC client keeps one HTTP/2 connection, so each client sticks to one pod until it
# reconnects (graspd closes connections idle for --max-connection-idle, 300 s; see the Deployment
# about --max-connection-age). Many clients spread fine; a few busy ones should use the headless
# Service below.
apiVersion: v1
kind: Service
metadata:
  name: graspd
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
---
# `graspd-headless`: DNS answers every ready pod's IP, for client-side balancing per call:
# target `dns:///graspd-headless:50051` with the round_robin policy (C++:
# ChannelArguments::SetLoadBalancingPolicyName("round_robin"); or the service config
# {"loadBalancingConfig":[{"round_robin":{}}]}). Only ready pods are published, so a draining pod
# (NOT_SERVING, then terminating) leaves DNS before it stops answering.
apiVersion: v1
kind: Service
metadata:
  name: graspd-headless
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
---
# `graspd-metrics`: the metrics port (plain HTTP, /metrics) for Prometheus alone — what the
# Prometheus Operator's ServiceMonitor (components/prometheus-operator) selects; the NetworkPolicy
# admits only the scraper's pods to it. Headless: the scraper lists every pod's endpoint.
apiVersion: v1
kind: Service
metadata:
  name: graspd-metrics
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: metrics
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
  ports:
    - name: metrics
      port: 9464
      targetPort: metrics
      protocol: TCP
      appProtocol: http
