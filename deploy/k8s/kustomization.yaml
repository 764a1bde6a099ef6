# kubectl apply -k deploy/k8s        (add `namespace: NAME` here to deploy into a namespace)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - model-repo-pvc.yaml
  - coordinator.yaml
  - worker.yaml
  - network-policy.yaml
  # The Secrets rtdiff-coordinator-tls, rtdiff-worker-tls and rtdiff-auth-tokens are created
  # with kubectl (deploy/README.md, "TLS and tokens"), not kept here.
  # model-loader.yaml is applied on its own, when models are to be copied in.
images:
  # Point this at wherever the image built from deploy/Dockerfile was pushed.
  - name: rtdiff
    newName: rtdiff
    newTag: 0.1.0
