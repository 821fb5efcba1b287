# Scale on CPU: a plan is pure CPU (~1.14 ms median on one core for the paper scenario), so CPU
# utilisation of the 2-core request tracks how many of the pod's 2 solve slots are busy.
# graspd does not queue: when every slot is busy a PlanGrasp is refused at once with
# RESOURCE_EXHAUSTED, and latency climbs as the slots fill. Capacity of one pod's worth (graspd
# with 2 slots, tests/bench/capacity.sh 1 2): a median 769 plans/s with the load generator on the
# same 2 cores; the cores alone bound it at 2 / 1.14 ms ~ 1,750 plans/s. Hence a 60 % target: a
# pod runs at roughly 0.6 of that before the HPA adds pods, leaving headroom for bursts while new
# pods start (3 to 12 pods: 6 to 24 cores).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: graspd
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: graspd
  minReplicas: 3  # = the Deployment's replicas (one per node for availability, see the spread)
  maxReplicas: 12
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 60
  behavior:
    # Up fast: refusals start as soon as slots run out, and a pod is ready within seconds.
    scaleUp:
      stabilizationWindowSeconds: 0
      selectPolicy: Max
      policies:
        - type: Percent
          value: 100
          periodSeconds: 30
        - type: Pods
          value: 3
          periodSeconds: 30
    # Down slowly: teleoperation load comes in sessions; a 5-minute window avoids flapping, and
    # one pod a minute keeps each drain (preStop + --shutdown-grace) well apart.
    scaleDown:
      stabilizationWindowSeconds: 300
      selectPolicy: Min
      policies:
        - type: Pods
          value: 1
          periodSeconds: 60
