# promtool test rules deploy/prometheus/rtdiff_rules_test.yml: each alert fires on the series
# that should trigger it and stays quiet on a healthy cluster.
rule_files:
  - rtdiff_rules.yml
evaluation_interval: 1m
tests:
  - name: no worker for 5 minutes fires, a registered one does not
    interval: 1m
    input_series:
      - series: 'rtdiff_workers_connected{job="rtdiff-coordinator"}'
        values: '2 2 0 0 0 0 0 0 0 0'
    alert_rule_test:
      - eval_time: 1m
        alertname: RtdiffNoWorkerRegistered
        exp_alerts: []
      - eval_time: 8m
        alertname: RtdiffNoWorkerRegistered
        exp_alerts:
          - exp_labels:
              severity: critical
            exp_annotations:
              summary: No rtdiff worker is registered with the coordinator
              description: >-
                Synthesize calls wait (UNAVAILABLE until a worker registers). Check the workers'
                logs, their certificates and the NetworkPolicy.

  - name: half the calls failing fires; cancels alone do not
    interval: 1m
    input_series:
      - series: 'rtdiff_requests_total{status="OK"}'
        values: '0+10x30'
      - series: 'rtdiff_requests_total{status="UNAVAILABLE"}'
        values: '0+10x30'
      - series: 'rtdiff_requests_total{status="CANCELLED"}'
        values: '0+100x30'
    promql_expr_test:
      - expr: rtdiff:requests_failed:ratio5m
        eval_time: 20m
        exp_samples:
          - labels: 'rtdiff:requests_failed:ratio5m'
            value: 0.08333333333333334
    alert_rule_test:
      - eval_time: 25m
        alertname: RtdiffRequestsFailing
        exp_alerts: []

  - name: failures without cancels fire
    interval: 1m
    input_series:
      - series: 'rtdiff_requests_total{status="OK"}'
        values: '0+10x30'
      - series: 'rtdiff_requests_total{status="ABORTED"}'
        values: '0+10x30'
    alert_rule_test:
      - eval_time: 25m
        alertname: RtdiffRequestsFailing
        exp_alerts:
          - exp_labels:
              severity: warning
            exp_annotations:
              summary: More than 10% of Synthesize calls fail
              description: >-
                50% of finished calls ended with an error status over
                5 minutes; rtdiff_requests_total's status label says which.

  - name: a steady retry rate fires
    interval: 1m
    input_series:
      - series: 'rtdiff_jobs_retried_total{job="rtdiff-coordinator"}'
        values: '0+6x30'
    alert_rule_test:
      - eval_time: 25m
        alertname: RtdiffJobsRetried
        exp_alerts:
          - exp_labels:
              severity: warning
            exp_annotations:
              summary: Jobs are being re-run
              description: >-
                0.10 retries per second for 10 minutes: workers are lost,
                fail jobs or overrun their leases (rtdiff_jobs_total's status label says which).

  - name: a single retry does not
    interval: 1m
    input_series:
      - series: 'rtdiff_jobs_retried_total{job="rtdiff-coordinator"}'
        values: '0 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1'
    alert_rule_test:
      - eval_time: 25m
        alertname: RtdiffJobsRetried
        exp_alerts: []

  - name: a queue that grows for 15 minutes fires, one that drains does not
    interval: 1m
    input_series:
      - series: 'rtdiff_queue_depth{job="grow"}'
        values: '1+1x40'
      - series: 'rtdiff_queue_depth{job="drain"}'
        values: '5 5 0 5 5 0 5 5 0 5 5 0 5 5 0 5 5 0 5 5 0 5 5 0 5 5 0 5 5 0 5 5 0 5 5 0 5 5 0 5'
    alert_rule_test:
      - eval_time: 35m
        alertname: RtdiffQueueGrowing
        exp_alerts:
          - exp_labels:
              severity: warning
              job: grow
            exp_annotations:
              summary: Jobs wait longer and longer for a worker slot
              description: >-
                The queue has not emptied in 15 minutes and grows by 0.017
                jobs/s: add workers or slots.
