# Scale on CPU: a plan is pure CPU (~1.14 ms median on one core for the paper scenario), so CPU
# utilisation of the 2-core request tracks how many of the pod's 2 solve slots are busy.
# graspd does not queue: when every slot is busy a PlanGrasp is refused at once with
# RESOURCE_EXHAUSTED, and latency climbs as the slots fill (open loop, 1 slot: ~570 plans/s
# capacity, p99 3.1 ms unloaded). Hence a 60 % target: a pod (2 slots, measured ~1,300 plans/s
# closed loop) runs at ~700-800 plans/s before the HPA adds pods, leaving headroom for bursts
# while new pods start. 3 pods ≈ 2,300 plans/s sustained; 12 pods ≈ 9,000 plans/s (24 cores).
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
