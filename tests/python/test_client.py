"""rtdiff.Client against a real coordinator and worker (conftest.py)."""
import os
import subprocess

import grpc
import h5py
import numpy as np
import pytest

import rtdiff
from conftest import PYTHON_DIR, free_port, rtdiff_cli

FAST = dict(sampling_steps=4)


def test_list_and_get_model_describe_the_checkpoint(service):
    with rtdiff.Client(service.target) as client:
        models = client.list_models()
        assert [m.ref for m in models] == ["tiny@1"]
        m = client.get_model("tiny")
        assert (m.name, m.version, m.env_name, m.direction) == ("tiny", "1", "maze2d-umaze",
                                                                "reverse")
        assert (m.horizon, m.obs_dim, m.action_dim, m.has_ood_detector) == (8, 4, 2, True)
        assert len(m.digest) == 64 and m == models[0]


def test_the_stream_is_exactly_n_rows_bit_identical_to_the_cli(service, workdir):
    n, seed = 3000, 7
    with rtdiff.Client(service.target) as client:
        stream = client.synthesize("tiny", n, seed=seed, **FAST)
        assert len(stream) == n and stream.total == n
        rows = 0
        for batch in stream:
            assert set(batch) == set(rtdiff.BATCH_KEYS)
            assert batch["observations"].dtype == np.float32
            assert batch["terminals"].dtype == np.bool_
            rows += len(batch["rewards"])
        assert rows == n
        assert stream.summary.transitions == n and stream.summary.model == "tiny@1"
        assert stream.summary.trajectories == len(stream.trajectories) > 0
        got = client.synthesize("tiny", n, seed=seed, **FAST).to_numpy()
    out = workdir / "cli.hdf5"
    rtdiff_cli("synthesize", "--server", service.target, "--model", "tiny", "--num-transitions",
               n, "--seed", seed, "--steps", 4, "--out", out)
    with h5py.File(out, "r") as f:
        for key in rtdiff.BATCH_KEYS:
            want = f[key][()]
            assert got[key].shape == want.shape, key
            assert np.array_equal(got[key], want.astype(got[key].dtype)), key
            if got[key].dtype == np.float32:  # bit for bit
                assert got[key].tobytes() == want.astype(np.float32).tobytes(), key


def test_cancel_frees_the_request_on_the_server(service):
    cancelled = service.metric('rtdiff_requests_total{status="CANCELLED"}')
    with rtdiff.Client(service.target) as client:
        stream = client.synthesize("tiny", 5_000_000, seed=1, **FAST)
        batches = iter(stream)
        next(batches)
        assert service.metric("rtdiff_requests_active") == 1
        stream.cancel()
        assert list(batches) == []  # the iteration ends; no summary
        assert stream.summary is None
    assert service.wait_metric('rtdiff_requests_total{status="CANCELLED"}',
                               lambda v: v == cancelled + 1), service.metrics()
    assert service.wait_metric("rtdiff_requests_active", lambda v: v == 0)


def test_leaving_a_with_block_cancels_the_call(service):
    cancelled = service.metric('rtdiff_requests_total{status="CANCELLED"}')
    with rtdiff.Client(service.target) as client:
        with client.synthesize("tiny", 5_000_000, seed=2, **FAST) as stream:
            for _ in stream:
                break
    assert service.wait_metric('rtdiff_requests_total{status="CANCELLED"}',
                               lambda v: v == cancelled + 1), service.metrics()
    assert service.wait_metric("rtdiff_requests_active", lambda v: v == 0)


def test_ctrl_c_cancels_the_call(service, tmp_path):
    """SIGINT in a process reading a stream: KeyboardInterrupt, and the server forgets the call."""
    cancelled = service.metric('rtdiff_requests_total{status="CANCELLED"}')
    script = tmp_path / "reader.py"
    script.write_text(
        "import sys, rtdiff\n"
        "sys.stdout.reconfigure(line_buffering=True)\n"
        "client = rtdiff.Client(sys.argv[1])\n"
        "try:\n"
        "    for i, b in enumerate(client.synthesize('tiny', 5_000_000, seed=3, sampling_steps=4)):\n"
        "        if i == 0: print('reading')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted')\n")
    env = {"PYTHONPATH": PYTHON_DIR}
    proc = subprocess.Popen(["/usr/bin/python3", str(script), service.target],
                            stdout=subprocess.PIPE, text=True, env=env)
    assert proc.stdout.readline().strip() == "reading"
    proc.send_signal(2)
    assert proc.stdout.readline().strip() == "interrupted"
    assert proc.wait(20) == 0
    assert service.wait_metric('rtdiff_requests_total{status="CANCELLED"}',
                               lambda v: v == cancelled + 1), service.metrics()


def test_errors_carry_the_grpc_code_and_the_servers_message(service):
    with rtdiff.Client(service.target) as client:
        with pytest.raises(rtdiff.RtdiffError) as e:
            client.get_model("no-such-model")
        assert e.value.code == grpc.StatusCode.NOT_FOUND
        assert "no-such-model" in e.value.details
        with pytest.raises(rtdiff.RtdiffError) as e:
            list(client.synthesize("no-such-model", 10))
        assert e.value.code == grpc.StatusCode.NOT_FOUND and "no-such-model" in str(e.value)
        with pytest.raises(rtdiff.RtdiffError) as e:
            list(client.synthesize("tiny", 10, noises_per_state=0))
        assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
        assert "noises_per_state" in e.value.details
        with pytest.raises(rtdiff.RtdiffError) as e:
            list(client.synthesize("tiny", 0))
        assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
        assert "num_transitions" in e.value.details
        with pytest.raises(TypeError, match="unknown option 'steps'"):
            client.synthesize("tiny", 10, steps=4)
        with pytest.raises(ValueError, match="rewards"):
            client.synthesize("tiny", 10, rewards="oracle")


def test_an_unreachable_server_is_unavailable_after_the_timeout():
    client = rtdiff.Client("127.0.0.1:%d" % free_port(), timeout=1.0)
    with pytest.raises(rtdiff.RtdiffError) as e:
        client.list_models()
    assert e.value.code == grpc.StatusCode.UNAVAILABLE
    with pytest.raises(rtdiff.RtdiffError) as e:
        list(client.synthesize("tiny", 10, timeout=1.0))
    assert e.value.code == grpc.StatusCode.UNAVAILABLE


def test_plaintext_beyond_loopback_is_refused_unless_insecure():
    with pytest.raises(ValueError, match="not a loopback address"):
        rtdiff.Client("10.255.255.1:50051")
    rtdiff.Client("10.255.255.1:50051", insecure=True).close()
    with pytest.raises(ValueError, match="tls_cert and tls_key"):
        rtdiff.Client("127.0.0.1:1", tls_ca="ca.pem", tls_cert="c.pem")


def test_save_npz_has_synthers_keys_and_dtypes(service, tmp_path):
    path = tmp_path / "aug.npz"
    with rtdiff.Client(service.target) as client:
        data = client.synthesize("tiny", 500, seed=4, **FAST).save_npz(str(path))
    with np.load(path) as z:
        assert sorted(z.files) == sorted(["observations", "actions", "rewards",
                                          "next_observations", "terminals"])
        assert all(z[k].dtype == np.float32 for k in z.files)
        assert z["observations"].shape == (500, 4) and z["actions"].shape == (500, 2)
        assert z["rewards"].shape == (500,) and z["terminals"].shape == (500,)
        assert set(np.unique(z["terminals"])) <= {0.0, 1.0}
        assert np.array_equal(z["observations"], data["observations"])
    loaded = rtdiff.load_npz(str(path))
    assert np.array_equal(loaded["terminals"], data["terminals"])
    with pytest.raises(ValueError, match="must end in .npz"):
        rtdiff.save_npz(str(tmp_path / "aug.bin"), data)


def test_save_hdf5_is_d4rls_layout_and_rtdiff_reads_it(service, tmp_path):
    path = tmp_path / "aug.hdf5"
    with rtdiff.Client(service.target) as client:
        client.synthesize("tiny", 400, seed=5, **FAST).save_hdf5(str(path), env_name="maze2d-umaze")
    with h5py.File(path, "r") as f:
        assert f["terminals"].dtype == np.bool_ and f["rewards"].shape == (400,)
        assert f.attrs["env_name"] == "maze2d-umaze"
    inspect = rtdiff_cli("dataset", "inspect", path)
    assert "400" in inspect.stdout


def test_pip_installs_the_package_from_its_source_folder(service, tmp_path):
    """`pip install client/python` (offline, Debian's pip and setuptools) generates the stubs;
    the installed package talks to the service."""
    import shutil
    here = os.path.dirname(os.path.abspath(__file__))
    repo = os.path.abspath(os.path.join(here, "..", ".."))
    source = tmp_path / "src"
    shutil.copytree(os.path.join(repo, "client", "python"), source,
                    ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    env = dict(os.environ, RTDIFF_PROTO_DIR=os.path.join(repo, "proto"))
    subprocess.run(["/usr/bin/python3", "-m", "pip", "install", "--quiet", "--no-deps",
                    "--no-index", "--no-build-isolation", "--target", str(tmp_path / "site"),
                    str(source)], check=True, env=env, capture_output=True, timeout=300)
    run = subprocess.run(
        ["/usr/bin/python3", "-c",
         "import rtdiff, sys; print(rtdiff.__file__); "
         "print([m.ref for m in rtdiff.Client(sys.argv[1]).list_models()])", service.target],
        env={"PYTHONPATH": str(tmp_path / "site")}, capture_output=True, text=True, timeout=60,
        cwd=str(tmp_path))
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == [str(tmp_path / "site" / "rtdiff" / "__init__.py"),
                                       "['tiny@1']"]


def test_a_stream_cut_by_a_coordinator_sigkill_resumes_with_the_same_rows(repo, workdir, tmp_path):
    """SIGKILL the coordinator mid-stream and start a new one on the same port: the Python stream
    resumes (SynthesizeRequest.resume) and yields exactly the rows of an uninterrupted stream."""
    from conftest import BIN, Process
    port = free_port()
    coordinator_args = [os.path.join(BIN, "rtdiff-coordinator"), "--listen",
                        "127.0.0.1:%d" % port, "--model-repo", str(repo), "--heartbeat-ms", "300"]
    coordinator = Process(coordinator_args, str(tmp_path / "coordinator-1.log"))
    target = coordinator.wait_for_line("rtdiff-coordinator listening on").split()[-1]
    worker = Process([os.path.join(BIN, "rtdiff-worker"), "--coordinator", target, "--threads",
                      "1", "--slots", "1", "--cache-dir", str(tmp_path / "cache"),
                      "--worker-id", "resume-1"], str(tmp_path / "worker.log"))
    worker.wait_for_line("rtdiff-worker")
    options = dict(sampling_steps=4, states_per_job=4, noises_per_state=2, ood_truncation=False)
    n = 4000
    try:
        with rtdiff.Client(target) as client:
            want = client.synthesize("tiny", n, seed=11, **options).to_numpy()
            stream = client.synthesize("tiny", n, seed=11, timeout=120, **options)
            parts = []
            second = None
            for i, batch in enumerate(stream):
                parts.append({k: np.array(v) for k, v in batch.items()})
                if i == 2:  # cut the stream: kill -9, then a new coordinator on the same port
                    coordinator.proc.kill()
                    coordinator.proc.wait()
                    coordinator.stop()
                    second = Process(coordinator_args, str(tmp_path / "coordinator-2.log"))
                    second.wait_for_line("rtdiff-coordinator listening on")
            assert second is not None, "the stream ended before it could be cut"
            got = {k: np.concatenate([p[k] for p in parts]) for k in rtdiff.BATCH_KEYS}
        assert stream.summary.resumes >= 1
        assert stream.summary.transitions == n and stream.received == n
        for key in rtdiff.BATCH_KEYS:
            assert got[key].tobytes() == want[key].tobytes(), key
        assert len(stream.trajectories) == stream.summary.trajectories
    finally:
        worker.stop()
        coordinator.stop()
        if second is not None:
            second.stop()

