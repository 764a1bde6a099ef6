"""Fixtures of the Python client's tests: a tiny trained checkpoint, a real rtdiff-coordinator
and rtdiff-worker on loopback (separate processes), and the `rtdiff` CLI, all from the build
directory named by RTDIFF_BUILD_DIR (the package itself is imported from <build>/python)."""
import os
import re
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

BUILD = os.path.abspath(os.environ.get("RTDIFF_BUILD_DIR", "build"))
BIN = os.path.join(BUILD, "bin")
PYTHON_DIR = os.path.join(BUILD, "python")
sys.path.insert(0, PYTHON_DIR)


def rtdiff_cli(*args, check=True):
    """Runs `rtdiff ARGS`; returns the CompletedProcess (stdout and stderr as text)."""
    run = subprocess.run([os.path.join(BIN, "rtdiff"), *map(str, args)], capture_output=True,
                         text=True, timeout=600)
    if check and run.returncode != 0:
        raise AssertionError("rtdiff %s failed (%d):\n%s%s" % (" ".join(map(str, args)),
                                                              run.returncode, run.stdout,
                                                              run.stderr))
    return run


def free_port():
    """A loopback port nothing listens on (bound and released: free until someone takes it)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Process:
    """A child process whose stdout lines are read for the address it prints."""

    def __init__(self, args, log_path):
        self.log_path = log_path
        self.log = open(log_path, "w")
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=self.log, text=True)

    def wait_for_line(self, prefix, seconds=60):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if line.startswith(prefix):
                return line.strip()
            if not line and self.proc.poll() is not None:
                break
        raise AssertionError("no '%s' line from %s; its log:\n%s"
                             % (prefix, self.proc.args[0], open(self.log_path).read()))

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(2)  # SIGINT: stop without draining
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()


@pytest.fixture(scope="session")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("rtdiff_python")


@pytest.fixture(scope="session")
def dataset(workdir):
    path = workdir / "data.hdf5"
    rtdiff_cli("dataset", "generate", "--env", "maze2d-umaze", "--steps", 4000, "--seed", 0,
               "--action-noise", 0.5, "--out", path)
    return path


@pytest.fixture(scope="session")
def repo(workdir, dataset):
    """A model repository holding `tiny` (version 1): a small reverse model, 40 steps."""
    root = workdir / "repo"
    rtdiff_cli("train", "--data", dataset, "--out", root / "tiny" / "1", "--direction", "reverse",
               "--horizon", 8, "--width", 32, "--depth", 1, "--steps", 40, "--seed", 0,
               "--threads", 1, "--ood-clusters", 4)
    return root


class Service:
    def __init__(self, target, metrics_port, worker_metrics_port, coordinator, worker):
        self.target = target
        self.metrics_port = metrics_port
        self.worker_metrics_port = worker_metrics_port
        self.coordinator = coordinator
        self.worker = worker

    def metrics(self):
        url = "http://127.0.0.1:%d/metrics" % self.metrics_port
        return urllib.request.urlopen(url, timeout=5).read().decode()

    def metric(self, sample):
        m = re.search(r"^%s ([0-9.e+-]+)$" % re.escape(sample), self.metrics(), re.M)
        return float(m.group(1)) if m else 0.0

    def wait_metric(self, sample, predicate, seconds=20):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if predicate(self.metric(sample)):
                return True
            time.sleep(0.1)
        return False


@pytest.fixture(scope="session")
def service(workdir, repo):
    """rtdiff-coordinator (plaintext on 127.0.0.1, metrics) and one rtdiff-worker (2 slots,
    metrics)."""
    coordinator = Process([os.path.join(BIN, "rtdiff-coordinator"), "--listen", "127.0.0.1:0",
                           "--model-repo", str(repo), "--metrics-listen", "127.0.0.1:0",
                           "--heartbeat-ms", "500"], str(workdir / "coordinator.log"))
    target = coordinator.wait_for_line("rtdiff-coordinator listening on").split()[-1]
    metrics_port = int(coordinator.wait_for_line("metrics on").rsplit(":", 1)[1])
    worker = Process([os.path.join(BIN, "rtdiff-worker"), "--coordinator", target, "--threads",
                      "1", "--slots", "2", "--cache-dir", str(workdir / "worker-cache"),
                      "--worker-id", "pytest-1", "--metrics-listen", "127.0.0.1:0"],
                     str(workdir / "worker.log"))
    worker_metrics_port = int(worker.wait_for_line("metrics on").rsplit(":", 1)[1])
    worker.wait_for_line("rtdiff-worker")
    s = Service(target, metrics_port, worker_metrics_port, coordinator, worker)
    assert s.wait_metric("rtdiff_workers_connected", lambda v: v == 1), s.metrics()
    yield s
    worker.stop()
    coordinator.stop()
