# Recording rules and alerts for rtdiff's metrics (docs/protocol.md, "Metrics"). Checked by
# `promtool check rules` and unit-tested by `promtool test rules rtdiff_rules_test.yml`.
groups:
  - name: rtdiff-recording
    rules:
      - record: rtdiff:requests:rate5m
        expr: sum by (status) (rate(rtdiff_requests_total[5m]))
      - record: rtdiff:requests_failed:ratio5m
        # Refusals and failures over every finished call; a client's own cancel is no failure.
        expr: |
          sum(rate(rtdiff_requests_total{status!~"OK|CANCELLED"}[5m]))
            / clamp_min(sum(rate(rtdiff_requests_total[5m])), 1e-9)
      - record: rtdiff:transitions:rate5m
        expr: sum(rate(rtdiff_transitions_total[5m]))
      - record: rtdiff:jobs_retried:rate5m
        expr: sum(rate(rtdiff_jobs_retried_total[5m]))
      - record: rtdiff:worker_job_duration_seconds:p50_5m
        expr: histogram_quantile(0.5, sum by (le) (rate(rtdiff_worker_job_duration_seconds_bucket[5m])))
      - record: rtdiff:worker_job_duration_seconds:p95_5m
        expr: histogram_quantile(0.95, sum by (le) (rate(rtdiff_worker_job_duration_seconds_bucket[5m])))
      - record: rtdiff:worker_busy_slots:sum
        expr: sum(rtdiff_worker_busy_slots)

  - name: rtdiff-alerts
    rules:
      - alert: RtdiffNoWorkerRegistered
        expr: max(rtdiff_workers_connected) == 0
        for: 5m
        labels:
          severity: critical
        annotations:
          summary: No rtdiff worker is registered with the coordinator
          description: >-
            Synthesize calls wait (UNAVAILABLE until a worker registers). Check the workers'
            logs, their certificates and the NetworkPolicy.
      - alert: RtdiffRequestsFailing
        expr: rtdiff:requests_failed:ratio5m > 0.1 and sum(rate(rtdiff_requests_total[5m])) > 0
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: More than 10% of Synthesize calls fail
          description: >-
            {{ $value | humanizePercentage }} of finished calls ended with an error status over
            5 minutes; rtdiff_requests_total's status label says which.
      - alert: RtdiffJobsRetried
        expr: rtdiff:jobs_retried:rate5m > 0.05
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: Jobs are being re-run
          description: >-
            {{ $value | printf "%.2f" }} retries per second for 10 minutes: workers are lost,
            fail jobs or overrun their leases (rtdiff_jobs_total's status label says which).
      - alert: RtdiffQueueGrowing
        expr: deriv(rtdiff_queue_depth[15m]) > 0 and min_over_time(rtdiff_queue_depth[15m]) > 0
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: Jobs wait longer and longer for a worker slot
          description: >-
            The queue has not emptied in 15 minutes and grows by {{ $value | printf "%.3f" }}
            jobs/s: add workers or slots.
