# Prometheus for an rtdiff cluster whose processes are found through target files: write the
# coordinator's and the workers' metrics addresses (--metrics-listen) into targets/*.yml
# (deploy/local_cluster.sh prints them; the e2e test writes them). Kubernetes: prometheus-k8s.yml.
#
#   prometheus --config.file=deploy/prometheus/prometheus.yml
#   promtool check config deploy/prometheus/prometheus.yml
global:
  scrape_interval: 15s
  scrape_timeout: 10s
  evaluation_interval: 15s

rule_files:
  - rtdiff_rules.yml

scrape_configs:
  - job_name: rtdiff-coordinator
    file_sd_configs:
      - files: [targets/coordinator.yml]
        refresh_interval: 30s
  - job_name: rtdiff-worker
    file_sd_configs:
      - files: [targets/workers.yml]
        refresh_interval: 30s
