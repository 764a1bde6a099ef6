# rtdiff-coordinator: the single stateful process of the service. Trainers call
# rtdiff.v1.SynthesisService on rtdiff-coordinator:50051; workers dial the same address.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: rtdiff-coordinator
  labels:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: coordinator
spec:
  # Exactly one: jobs, retries and worker registrations live in this process's memory. Two
  # coordinators behind one Service would split the workers and the requests between them.
  replicas: 1
  # Recreate, not RollingUpdate: a surge pod would be a second coordinator for a while, and a
  # ReadWriteOnce model volume cannot attach to two nodes. Workers reconnect on their own
  # (back-off up to 5 s) once the new pod listens; requests in flight fail with UNAVAILABLE.
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: rtdiff
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: rtdiff
        app.kubernetes.io/component: coordinator
      annotations:
        # For a Prometheus "kubernetes-pods" scrape job (the common annotation convention).
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM: health NOT_SERVING, new requests refused, running ones get --drain-seconds (20)
      # to finish; the rest end with UNAVAILABLE (clients resume them on the next coordinator),
      # then a 5 s gRPC grace period: 20 + 5 inside 30 s.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001   # the image's rtdiff user
        runAsGroup: 10001
        # Volumes that support ownership management are made group-readable for GID 10001, so
        # checkpoints copied in by another UID stay readable.
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: coordinator
          image: rtdiff:0.1.0   # replaced by the `images:` entry of kustomization.yaml
          imagePullPolicy: IfNotPresent
          args:
            - rtdiff-coordinator
            # 0.0.0.0, not 127.0.0.1: probes and the Service reach the pod IP. (gRPC binds this
            # dual-stack.)
            - --listen=0.0.0.0:50051
            - --model-repo=/models
            - --metrics-listen=0.0.0.0:8080
            # TLS, worker identities and client tokens (docs/security.md). The Secrets are mounted
            # as whole volumes, not with subPath, so a rotated Secret reaches the files and the
            # coordinator picks it up (certificates every 30 s, tokens within a second).
            - --tls-cert=/etc/rtdiff/tls/tls.crt
            - --tls-key=/etc/rtdiff/tls/tls.key
            - --tls-ca=/etc/rtdiff/tls/ca.crt
            - --auth-tokens=/etc/rtdiff/tokens/auth-tokens
            # Plaintext, health only: what the kubelet's gRPC probe can reach without a client
            # certificate (the TLS port would refuse the probe's plaintext handshake).
            - --health-listen=0.0.0.0:50053
          env:
            # The coordinator does no linear algebra, but LibTorch loads OpenBLAS, which starts a
            # thread pool the size of the node's core count at load time. One is enough.
            - name: OPENBLAS_NUM_THREADS
              value: "1"
          ports:
            - name: grpc
              containerPort: 50051
            - name: health
              containerPort: 50053
            - name: metrics
              containerPort: 8080
          # Serving from the repository's first scan: checkpoints are hashed (SHA-256) before the
          # port opens, so a large repository delays the first "listening". Up to 5 minutes here.
          startupProbe:
            tcpSocket:
              port: 50051
            periodSeconds: 5
            failureThreshold: 60
          # Liveness: a TCP connect, NOT gRPC health on service "". The coordinator reports the
          # same status for "" as for rtdiff.v1.SynthesisService (SERVING only with >= 1 model
          # and >= 1 worker; checked with a real health request), so a gRPC liveness probe would
          # restart a healthy coordinator whenever it has no worker or an empty repository, and
          # every restart drops all worker connections.
          livenessProbe:
            tcpSocket:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          # Readiness: gRPC health for the service itself: ready = it can serve a Synthesize
          # request (>= 1 model and >= 1 worker). It must not gate the workers' way in, hence
          # publishNotReadyAddresses on the Service below; what it does give is an honest READY
          # column and `kubectl wait --for=condition=Ready pod -l app.kubernetes.io/component=coordinator`
          # for clients and CI. grpc probes need Kubernetes >= 1.24 (GA in 1.27) and a port
          # number (named ports are not allowed for grpc).
          readinessProbe:
            grpc:
              port: 50053   # the health-only port (--health-listen)
              service: rtdiff.v1.SynthesisService
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          resources:
            # The coordinator runs no models: it streams checkpoints and transitions. Measured
            # here with a tiny model: ~170 MB resident. Tune with real models and request rates.
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true   # it writes nothing; /tmp below just in case
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: models
              mountPath: /models
              readOnly: true
            - name: tls
              mountPath: /etc/rtdiff/tls
              readOnly: true
            - name: tokens
              mountPath: /etc/rtdiff/tokens
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        # kubectl create secret generic rtdiff-coordinator-tls --from-file=tls.crt=certs/coordinator.pem
        #   --from-file=tls.key=certs/coordinator.key --from-file=ca.crt=certs/ca.pem
        - name: tls
          secret:
            secretName: rtdiff-coordinator-tls
            defaultMode: 0440
        # kubectl create secret generic rtdiff-auth-tokens --from-file=auth-tokens=tokens.txt
        - name: tokens
          secret:
            secretName: rtdiff-auth-tokens
            defaultMode: 0440
        - name: models
          persistentVolumeClaim:
            claimName: rtdiff-model-repo
            readOnly: true
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
---
apiVersion: v1
kind: Service
metadata:
  name: rtdiff-coordinator   # workers use --coordinator rtdiff-coordinator:50051
  labels:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: coordinator
  # No prometheus.io annotations here: the pod carries them, and annotating both would make a
  # setup with both a pods and a service-endpoints job scrape the coordinator twice.
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: coordinator
  # The coordinator becomes ready only once a worker has registered, and workers register through
  # this Service: without this the Service would have no endpoints until a worker connected,
  # which no worker could do (deadlock). With it the pod is an endpoint while it runs, ready or
  # not; a client arriving before any worker gets a fast UNAVAILABLE from the coordinator (its
  # documented "no worker: fail fast"), not a hang.
  publishNotReadyAddresses: true
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc   # a hint for meshes / ingress: gRPC over TLS (mTLS for workers)
    - name: metrics
      port: 8080
      targetPort: metrics
