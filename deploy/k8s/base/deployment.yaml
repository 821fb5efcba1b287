# graspd: stateless, so a plain Deployment. Every number below is explained where it is set.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: graspd
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
spec:
  # = the HPA's minReplicas: three pods on three nodes survive one node loss plus one voluntary
  # disruption (PDB maxUnavailable 1). Note: once the HPA has scaled up, re-applying this file
  # resets the count to 3 until the HPA scales up again; drop this field in an overlay if that
  # matters (the HPA then owns it).
  replicas: 3
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: graspd
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0  # never below the serving count during a rollout
  template:
    metadata:
      labels:
        app.kubernetes.io/name: graspd
        app.kubernetes.io/component: server
      annotations:
        # For Prometheus' usual kubernetes-pods scrape job (--metrics-listen below).
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      serviceAccountName: graspd
      automountServiceAccountToken: false  # graspd never calls the Kubernetes API
      enableServiceLinks: false            # no *_SERVICE_HOST variables; graspd reads none
      # Drain budget: preStop sleep (5 s) + graspd's --shutdown-grace (10 s) = 15 s, + 10 s for
      # gRPC's shutdown and exit. The preStop time counts against this period, so it must exceed
      # their sum or kubelet SIGKILLs graspd mid-drain (exit 137 instead of a clean exit 0).
      terminationGracePeriodSeconds: 25
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001   # the image's user (deploy/Dockerfile)
        runAsGroup: 10001
        fsGroup: 10001     # mounted ConfigMap/Secret files are group-readable by graspd
        seccompProfile:
          type: RuntimeDefault
      # Spread over nodes (and zones where there are several): with maxSkew 1 on hostname, the
      # first pods go to distinct nodes; beyond one pod per node they double up evenly, so the
      # HPA is never blocked by the node count (unlike required pod anti-affinity). Zones are
      # best effort (single-zone clusters are common).
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: DoNotSchedule
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: graspd
              app.kubernetes.io/component: server
        - maxSkew: 1
          topologyKey: topology.kubernetes.io/zone
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: graspd
              app.kubernetes.io/component: server
      containers:
        - name: graspd
          image: localhost/graspplan/graspd:latest
          imagePullPolicy: IfNotPresent
          # The image's ENTRYPOINT is graspd; these are its flags (graspd --help).
          args:
            - --listen=0.0.0.0:50051
            - --metrics-listen=0.0.0.0:9464
            - --hands-dir=/etc/graspd/hands
            # MUST equal the CPU limit below (cores). graspd's default is
            # std::thread::hardware_concurrency(), which in a container is the NODE's core count,
            # not the limit: on a 32-core node it would run 32 solves on 2 throttled cores and
            # every plan's latency would balloon instead of the extra calls being refused at once.
            - --max-concurrent-solves=2
            # In-flight calls get this long to finish after SIGTERM (see terminationGracePeriodSeconds).
            - --shutdown-grace=10
            # Not set: --max-connection-age (off by default). It would make long-lived ClusterIP
            # clients reconnect and spread over pods the HPA added, but it also cuts every call
            # still open after age + --shutdown-grace, i.e. teleoperation StreamPlanGrasp sessions
            # longer than that. Unary-only fleets behind `graspd` may add e.g.
            # --max-connection-age=300; streaming clients should use graspd-headless + round_robin.
            - --log-format=json
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9464
              protocol: TCP
          # CPU: one core per solve slot, request = limit = --max-concurrent-solves. A plan is
          # single-threaded CPU work (~1.14 ms median for the paper scenario on one core); with
          # 2 slots one graspd answered a median 769 plans/s (tests/bench/capacity.sh 1 2, the
          # load generator on the same 2 cores), p50 3.8 ms, p99 10 ms. More slots than cores only adds
          # CFS throttling (latency); fewer leaves paid cores idle.
          # Memory (measured RSS of graspd, Release build, these args and hands directory):
          #   idle after start-up                                       ~21 MiB
          #   after ~2,000 paper + ~4,400 tri3 plans (2-64 callers,
          #   ~25,000 more refused as saturated)                       ~28 MiB (peak 31 MiB)
          #   48 distinct 1 MiB inline-URDF hands, 16 callers           ~68 MiB (peak 80-90 MiB)
          #   96 concurrent 3.9 MB requests (refused: URDF size cap)    ~77 MiB (peak 94 MiB)
          # Steady state is ~30 MiB; large inline hands are what costs memory (each request's
          # text, and up to --inline-hand-cache 32 parsed hands). 256 MiB is ~2.7x the worst peak
          # seen. The theoretical worst case is higher (up to --max-threads 256 calls each holding
          # a --max-message-bytes 4 MiB request): lower those flags if untrusted clients can reach
          # graspd; an OOM kill costs one replica, which the others cover.
          # request = limit for both: Guaranteed QoS (not evicted under node memory pressure
          # before Burstable pods; with the static CPU manager policy, exclusive cores).
          resources:
            requests:
              cpu: "2"
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 256Mi
          # Native gRPC probes (grpc.health.v1, plaintext; the port must be a number). graspd is
          # SERVING once the hands are loaded and NOT_SERVING while draining.
          # Start-up loads and checks every hand (milliseconds for small URDFs); up to 30 s is
          # allowed for large hands directories before liveness takes over.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 1
            timeoutSeconds: 2
            failureThreshold: 30
          # Readiness on the planner service: takes a pod out of both Services as soon as it
          # drains (NOT_SERVING), and while it is not answering health checks.
          readinessProbe:
            grpc:
              port: 50051
              service: graspplan.v1.GraspPlannerService
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
            successThreshold: 1
          # Liveness on the overall status (""): a wedged server is restarted after 3 failures
          # 10 s apart. Health checks take no solve slot, so a saturated pod still answers them.
          # Three failures span >= 20 s, all the NOT_SERVING time the grace period leaves after
          # the preStop (25 - 5 s), so a draining pod is never restarted by this probe.
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          lifecycle:
            # Endpoint removal reaches kube-proxy, DNS and client resolvers asynchronously after a
            # pod starts terminating; graspd keeps serving normally for these 5 s, then gets
            # SIGTERM and drains. `sleep` is coreutils in the runtime image (exec, not the newer
            # native preStop sleep action, which older clusters lack).
            preStop:
              exec:
                command: ["sleep", "5"]
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001
            runAsGroup: 10001
            readOnlyRootFilesystem: true  # graspd writes nothing but stderr
            allowPrivilegeEscalation: false
            privileged: false
            capabilities:
              drop: ["ALL"]
            seccompProfile:
              type: RuntimeDefault
          volumeMounts:
            - name: hands
              mountPath: /etc/graspd/hands
              readOnly: true
      volumes:
        - name: hands
          configMap:
            name: graspd-hands
