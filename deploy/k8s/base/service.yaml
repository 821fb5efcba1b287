# Two Services over the same pods.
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
    - name: metrics
      port: 9464
      targetPort: metrics
      protocol: TCP
      appProtocol: http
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
