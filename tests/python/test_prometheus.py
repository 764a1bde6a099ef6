"""deploy/prometheus and deploy/grafana: promtool's checks and rule unit tests, and Debian's real
Prometheus server scraping a running coordinator and worker with the committed configuration."""
import json
import os
import re
import shutil
import subprocess
import time
import urllib.parse
import urllib.request

import pytest

import rtdiff
from conftest import free_port

HERE = os.path.dirname(os.path.abspath(__file__))
DEPLOY = os.path.abspath(os.path.join(HERE, "..", "..", "deploy"))
PROMETHEUS = os.path.join(DEPLOY, "prometheus")
DASHBOARD = os.path.join(DEPLOY, "grafana", "rtdiff-dashboard.json")


def promtool(*args):
    return subprocess.run(["promtool", *args], capture_output=True, text=True, timeout=60,
                          cwd=PROMETHEUS)


@pytest.mark.parametrize("config", ["prometheus.yml", "prometheus-k8s.yml"])
def test_promtool_accepts_the_configs(config):
    run = promtool("check", "config", config)
    assert run.returncode == 0, run.stdout + run.stderr


def test_promtool_accepts_the_rules_and_their_unit_tests_pass():
    run = promtool("check", "rules", "rtdiff_rules.yml")
    assert run.returncode == 0, run.stdout + run.stderr
    run = promtool("test", "rules", "rtdiff_rules_test.yml")
    assert run.returncode == 0, run.stdout + run.stderr


def dashboard_exprs():
    panels = json.load(open(DASHBOARD))["panels"]
    return [t["expr"] for p in panels for t in p["targets"]]


def api(port, path, **params):
    url = "http://127.0.0.1:%d/api/v1/%s?%s" % (port, path, urllib.parse.urlencode(params))
    body = json.loads(urllib.request.urlopen(url, timeout=10).read())
    assert body["status"] == "success", body
    return body["data"]


def test_a_real_prometheus_scrapes_the_series_the_rules_and_dashboard_use(service, tmp_path):
    # Traffic first, so the counters and the job-duration histogram have samples.
    with rtdiff.Client(service.target) as client:
        assert len(client.synthesize("tiny", 600, seed=9, sampling_steps=4).to_numpy()["rewards"]) \
            == 600
    # The committed configuration, with 1 s intervals instead of 15 s.
    config = open(os.path.join(PROMETHEUS, "prometheus.yml")).read()
    config = config.replace("scrape_interval: 15s", "scrape_interval: 1s")
    config = config.replace("evaluation_interval: 15s", "evaluation_interval: 1s")
    config = config.replace("scrape_timeout: 10s", "scrape_timeout: 1s")
    config = config.replace("refresh_interval: 30s", "refresh_interval: 1s")
    (tmp_path / "prometheus.yml").write_text(config)
    shutil.copy(os.path.join(PROMETHEUS, "rtdiff_rules.yml"), tmp_path)
    (tmp_path / "targets").mkdir()
    (tmp_path / "targets" / "coordinator.yml").write_text(
        '- targets: ["127.0.0.1:%d"]\n' % service.metrics_port)
    (tmp_path / "targets" / "workers.yml").write_text(
        '- targets: ["127.0.0.1:%d"]\n' % service.worker_metrics_port)
    port = free_port()
    log = open(tmp_path / "prometheus.log", "w")
    server = subprocess.Popen(
        ["prometheus", "--config.file=%s" % (tmp_path / "prometheus.yml"),
         "--storage.tsdb.path=%s" % (tmp_path / "data"),
         "--web.listen-address=127.0.0.1:%d" % port], stdout=log, stderr=log)
    try:
        deadline = time.monotonic() + 90
        up = {}
        while time.monotonic() < deadline:
            try:
                targets = api(port, "targets")["activeTargets"]
                up = {t["labels"]["job"]: t["health"] for t in targets}
                if up == {"rtdiff-coordinator": "up", "rtdiff-worker": "up"}:
                    break
            except OSError:
                pass
            time.sleep(0.5)
        assert up == {"rtdiff-coordinator": "up", "rtdiff-worker": "up"}, \
            open(tmp_path / "prometheus.log").read()[-3000:]

        def value(query):
            result = api(port, "query", query=query)["result"]
            return [float(r["value"][1]) for r in result]
        assert value('rtdiff_requests_total{status="OK"}')[0] >= 1
        assert value("rtdiff_transitions_total")[0] >= 600
        assert value("rtdiff_workers_connected") == [1.0]
        assert value("sum(rtdiff_worker_job_duration_seconds_count)")[0] >= 1
        assert len(value("rtdiff_worker_job_duration_seconds_bucket")) > 1
        # The recording rules are evaluated (a series exists once a rule group has run).
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not value("rtdiff:transitions:rate5m"):
            time.sleep(0.5)
        assert value("rtdiff:transitions:rate5m")
        groups = {g["name"]: [r["name"] for r in g["rules"]] for g in api(port, "rules")["groups"]}
        assert groups["rtdiff-alerts"] == ["RtdiffNoWorkerRegistered", "RtdiffRequestsFailing",
                                           "RtdiffJobsRetried", "RtdiffQueueGrowing"]
        # Every rtdiff_ metric the rules and the dashboard name is one the processes export.
        names = set(api(port, "label/__name__/values"))
        rules = [line for line in open(os.path.join(PROMETHEUS, "rtdiff_rules.yml"))
                 if not line.lstrip().startswith("#")]
        text = "".join(rules) + "\n".join(dashboard_exprs())
        used = set(re.findall(r"\brtdiff_[a-z_]+", text))
        exported = {n for n in names if n.startswith("rtdiff_")}
        histogram_parts = {n + s for n in exported for s in ("_bucket", "_sum", "_count")}
        # Counters and gauges that only appear once they have a sample here:
        not_yet = {"rtdiff_auth_refused_total"}
        assert used - exported - histogram_parts - not_yet == set()
        # Every dashboard query is valid PromQL on this server.
        for expr in dashboard_exprs():
            api(port, "query", query=expr)
    finally:
        server.terminate()
        server.wait(30)
        log.close()
