# Prometheus inside the cluster of deploy/k8s, in the same namespace: the coordinator through its
# Service (rtdiff-coordinator, port "metrics" 8080) and every worker pod through the headless
# Service rtdiff-worker-metrics (one DNS A record per pod, deploy/k8s/worker.yaml). DNS service
# discovery rather than kubernetes_sd_configs: it needs no API access, and Debian's Prometheus is
# built without the Kubernetes discovery.
#
#   promtool check config deploy/prometheus/prometheus-k8s.yml
global:
  scrape_interval: 15s
  scrape_timeout: 10s
  evaluation_interval: 15s

rule_files:
  - rtdiff_rules.yml

scrape_configs:
  - job_name: rtdiff-coordinator
    static_configs:
      - targets: ["rtdiff-coordinator:8080"]
  - job_name: rtdiff-worker
    dns_sd_configs:
      - names: [rtdiff-worker-metrics]
        type: A
        port: 8080
        refresh_interval: 30s
