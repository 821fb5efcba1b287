# Voluntary disruptions (node drains, cluster upgrades) take down at most one graspd at a time.
# maxUnavailable rather than minAvailable so it stays right whatever replica count the HPA chose.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: graspd
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: graspd
      app.kubernetes.io/component: server
