# The model repository: checkpoints in <volume>/<name>/<version>/, as written by
# `rtdiff train --out REPO/NAME/VERSION`. Mounted read-only into the coordinator (which only
# reads it, rescanning every 10 s, so models copied in later appear without a restart) and
# read-write into the optional model-loader pod (model-loader.yaml) that puts checkpoints in.
# Workers never mount it: they fetch checkpoints from the coordinator by digest.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: rtdiff-model-repo
  labels:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: model-repo
spec:
  # ReadWriteOnce works with any storage class; a ReadWriteOnce volume can still be mounted by
  # several pods on one node (the coordinator and the loader; the loader's affinity puts it there).
  # With ReadWriteMany / ReadOnlyMany storage (NFS, CephFS, ...) the affinity is unnecessary.
  accessModes: ["ReadWriteOnce"]
  # storageClassName: standard   # uncomment to pick a class other than the cluster default
  resources:
    requests:
      storage: 20Gi
