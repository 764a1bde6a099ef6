# Optional helper for putting checkpoints into the model repository volume:
#   kubectl apply -f deploy/k8s/model-loader.yaml
#   kubectl wait --for=condition=Ready pod/rtdiff-model-loader
#   kubectl cp /path/to/repo/maze rtdiff-model-loader:/models/maze   # REPO/<name>/<version>/
#   kubectl delete pod rtdiff-model-loader
# The coordinator rescans the repository every 10 s and serves new versions without a restart.
# (kubectl cp needs tar in the image: debian:12 has it.)
apiVersion: v1
kind: Pod
metadata:
  name: rtdiff-model-loader
  labels:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: model-loader
spec:
  restartPolicy: Never
  securityContext:
    runAsNonRoot: true
    runAsUser: 10001
    runAsGroup: 10001
    fsGroup: 10001   # the volume becomes writable for the rtdiff group
    seccompProfile:
      type: RuntimeDefault
  # A ReadWriteOnce volume is mounted on one node only: go where the coordinator runs (it must be
  # running; with ReadWriteMany storage delete this affinity).
  affinity:
    podAffinity:
      requiredDuringSchedulingIgnoredDuringExecution:
        - topologyKey: kubernetes.io/hostname
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: rtdiff
              app.kubernetes.io/component: coordinator
  containers:
    - name: loader
      image: rtdiff:0.1.0   # the same image (kubectl apply -f does not apply kustomize's images:)
      imagePullPolicy: IfNotPresent
      # Idles until deleted; `kubectl exec` into it to run e.g. `rtdiff model ...` on the files.
      command: ["sleep", "infinity"]
      resources:
        requests:
          cpu: 100m
          memory: 128Mi
        limits:
          cpu: "1"
          memory: 1Gi
      securityContext:
        allowPrivilegeEscalation: false
        capabilities:
          drop: ["ALL"]
      volumeMounts:
        - name: models
          mountPath: /models
  volumes:
    - name: models
      persistentVolumeClaim:
        claimName: rtdiff-model-repo
