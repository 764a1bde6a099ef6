# Who may reach the coordinator (docs/security.md). TLS and tokens decide what a caller may do;
# this keeps everyone else off the port in the first place. Needs a CNI that enforces
# NetworkPolicy (Calico, Cilium, ...); on one that does not, it is ignored.
#
#   50051 (gRPC, TLS): workers (WorkerGateway) and pods labelled rtdiff.io/client: "true"
#                      (trainers: SynthesisService)
#   50053 (health):    any pod in the namespace (kubelet probes come from the node and are not
#                      subject to NetworkPolicy on the common CNIs)
#   8080 (metrics):    any pod in the namespace (a Prometheus elsewhere needs a rule here)
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: rtdiff-coordinator
  labels:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: coordinator
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: rtdiff
      app.kubernetes.io/component: coordinator
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: rtdiff
              app.kubernetes.io/component: worker
        - podSelector:
            matchLabels:
              rtdiff.io/client: "true"
      ports:
        - port: 50051
          protocol: TCP
    - from:
        - podSelector: {}
      ports:
        - port: 50053
          protocol: TCP
        - port: 8080
          protocol: TCP
---
# Workers accept no connections except probes and metrics scrapes.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: rtdiff-worker
  labels:
    app.kubernetes.io/name: rtdiff
    app.kubernetes.io/component: worker
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: rtdiff
      app.kubernetes.io/component: worker
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector: {}
      ports:
        - port: 50052
          protocol: TCP
        - port: 8080
          protocol: TCP
