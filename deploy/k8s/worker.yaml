# rtdiff-worker: stateless compute. Each worker dials the coordinator, registers its slots,
# fetches checkpoints by digest into its cache and runs synthesis jobs. Scale with
#   kubectl scale deployment/rtdiff-worker --replicas=N
apiVersion: apps/v1
kind: Deployment
metadata:
  name: rtdiff-worker
  labels:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: worker
spec:
  replicas: 3   # N workers
  strategy:
    type: RollingUpdate
    rollingUpdate:
      # Keep the capacity during a rollout: a new worker must be registered (ready) before an
      # old one stops. A stopped worker's unfinished jobs are re-run elsewhere by the coordinator.
      maxUnavailable: 0
      maxSurge: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: rtdiff
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: rtdiff
        app.kubernetes.io/component: worker
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM drains the worker: running jobs get --drain-seconds (30) to finish, then are
      # handed back; results are flushed and it exits 0. 30 + 15 s leaves room for the flush.
      terminationGracePeriodSeconds: 45
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # Spread workers over nodes when possible (not required: a small cluster still schedules).
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: rtdiff
              app.kubernetes.io/component: worker
      containers:
        - name: worker
          image: rtdiff:0.1.0   # replaced by the `images:` entry of kustomization.yaml
          imagePullPolicy: IfNotPresent
          args:
            - rtdiff-worker
            - --coordinator=rtdiff-coordinator:50051
            # mTLS to the coordinator: every replica shows the pool's worker certificate
            # (spiffe://rtdiff/worker/pool) and registers as spiffe://rtdiff/worker/pool#$(POD_NAME).
            - --tls-cert=/etc/rtdiff/tls/tls.crt
            - --tls-key=/etc/rtdiff/tls/tls.key
            - --tls-ca=/etc/rtdiff/tls/ca.crt
            # threads x slots = the CPU limit below (2 x 1 = 2). Keep them in step when changing
            # either. --threads 0 would mean every core the container can see (the node's, not
            # the cgroup CPU quota), i.e. heavy throttling. All workers should use the same
            # --threads: synthesized transitions depend on it, and with equal settings a request
            # is bit-identical whichever workers ran its jobs.
            - --threads=2
            - --slots=1
            - --drain-seconds=30
            - --cache-dir=/var/cache/rtdiff
            - --health-listen=0.0.0.0:50052
            - --metrics-listen=0.0.0.0:8080
            # The pod name: stable across container restarts, so a restarted worker replaces its
            # old registration at once instead of waiting for the heartbeat timeout.
            - --worker-id=$(POD_NAME)
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # OpenBLAS starts its thread pool when the library loads, before main(), sized to the
            # node's cores; this sizes it to the CPU limit instead. The worker then sets the
            # thread count to --threads itself.
            - name: OPENBLAS_NUM_THREADS
              value: "2"
          ports:
            - name: health
              containerPort: 50052
            - name: metrics
              containerPort: 8080
          # Readiness: gRPC health on "" = SERVING while registered with the coordinator. Nothing
          # routes traffic to workers (they dial out); readiness gates the rollout above and
          # shows which workers are registered.
          readinessProbe:
            grpc:
              port: 50052   # grpc probes take a port number, not a name
              service: ""
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          # Liveness: a TCP connect to the health port, NOT gRPC health. A worker is NOT_SERVING
          # whenever the coordinator is unreachable (e.g. while it restarts), and restarting the
          # worker cannot fix that; it reconnects by itself. Under a gRPC liveness probe a long
          # coordinator outage would push every worker into CrashLoopBackOff, whose back-off
          # (up to 5 minutes) would then delay recovery.
          livenessProbe:
            tcpSocket:
              port: 50052
            initialDelaySeconds: 5
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          resources:
            # requests == limits: Guaranteed QoS, so the static CPU manager policy (if enabled)
            # can pin whole cores. Measured here with a tiny model: ~170-190 MB resident; real
            # checkpoints (width 1024, depth 6) and K x n = 256 noises per job need more: measure
            # and adjust.
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true   # writes go to the cache volume and /tmp only
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: cache
              mountPath: /var/cache/rtdiff
            - name: tls
              mountPath: /etc/rtdiff/tls   # the whole Secret, not subPath: rotation reaches it
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        # kubectl create secret generic rtdiff-worker-tls --from-file=tls.crt=certs/worker-pool.pem
        #   --from-file=tls.key=certs/worker-pool.key --from-file=ca.crt=certs/ca.pem
        - name: tls
          secret:
            secretName: rtdiff-worker-tls
            defaultMode: 0440
        # Checkpoint cache, one per pod (a fresh pod fetches what it needs from the coordinator).
        # Files count against the node's ephemeral storage; past sizeLimit the pod is evicted, so
        # leave room for every model version the workers may be asked to run.
        - name: cache
          emptyDir:
            sizeLimit: 8Gi
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
---
# Headless: one DNS A record per worker pod, for Prometheus' DNS discovery
# (deploy/prometheus/prometheus-k8s.yml). Not-ready workers are listed too: a draining or
# unregistered worker's metrics are what an operator wants to see.
apiVersion: v1
kind: Service
metadata:
  name: rtdiff-worker-metrics
  labels:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: worker
spec:
  clusterIP: None
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: worker
  ports:
    - name: metrics
      port: 8080
      targetPort: metrics
