"""rtdiff.Client: the Python client of rtdiff.v1.SynthesisService (docs/python.md).

Mirrors the C++ SynthesisClient (client/lib/synthesis_client.h): every call has a deadline;
UNAVAILABLE is retried with backoff (100 ms doubling to 2 s) until it; a Synthesize stream is
checked to hold exactly N transitions in order with a summary that agrees, and an interrupted
stream is resumed where it was (SynthesizeRequest.resume, the model pinned to its name@version)
so the rows it yields are those of an uninterrupted stream, each once.
"""
from __future__ import annotations

import dataclasses
import ipaddress
import socket
import time
from typing import Dict, Iterator, List, Optional

import grpc
import numpy as np

from rtdiff import _wire
from rtdiff.v1 import synthesis_pb2 as pb
from rtdiff.v1 import synthesis_pb2_grpc as pb_grpc

_SYNTHESIZE = "/rtdiff.v1.SynthesisService/Synthesize"
# The options are the proto's SynthesisOptions fields, named as the options table of
# common/synthesis/synthesis_options.h names them; the coordinator checks their ranges.
_OPTIONS = tuple(f.name for f in pb.SynthesisOptions.DESCRIPTOR.fields)
# "model" -> REWARD_SOURCE_MODEL, "env" -> REWARD_SOURCE_ENV (UNSPECIFIED is not a choice).
_REWARDS = {v.name[len("REWARD_SOURCE_"):].lower(): v.number
            for v in pb.RewardSource.DESCRIPTOR.values if v.number != 0}
# The keys of every batch: D4RL's, plus next_observations and timeouts.
BATCH_KEYS = ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts")


class RtdiffError(Exception):
    """A call that failed: `code` is the grpc.StatusCode (the server's, or DATA_LOSS for a stream
    that broke its contract), `details` the server's message."""

    def __init__(self, code: grpc.StatusCode, details: str):
        super().__init__("%s: %s" % (code.name, details))
        self.code = code
        self.details = details


@dataclasses.dataclass(frozen=True)
class ModelInfo:
    name: str
    version: str
    env_name: str
    direction: str  # reverse | forward | transition
    horizon: int
    obs_dim: int
    action_dim: int
    has_ood_detector: bool
    digest: str  # sha256 of the checkpoint's manifest: its identity

    @property
    def ref(self) -> str:
        """name@version, the exact model a request can pin."""
        return "%s@%s" % (self.name, self.version)


@dataclasses.dataclass
class Summary:
    transitions: int
    trajectories: int
    jobs: int
    jobs_retried: int
    truncated_trajectories: int
    length_histogram: List[int]
    wall_seconds: float
    model: str  # name@version used
    resumes: int = 0  # times the stream was interrupted and resumed


def _model_info(m) -> ModelInfo:
    return ModelInfo(m.name, m.version, m.env_name, m.direction, m.horizon, m.obs_dim,
                     m.action_dim, m.has_ood_detector, m.digest)


def _is_loopback(target: str) -> bool:
    host = target.rsplit(":", 1)[0].strip("[]")
    if host.startswith("unix:") or host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        try:
            return all(ipaddress.ip_address(a[4][0]).is_loopback
                       for a in socket.getaddrinfo(host, None))
        except OSError:
            return False


def _read(path: Optional[str], what: str) -> Optional[bytes]:
    if path is None:
        return None
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as e:
        raise ValueError("%s %s: %s" % (what, path, e.strerror)) from None


class Client:
    """A client for the coordinator at `target` ("host:port").

    TLS when `tls_ca` is given (the server verified against that CA; `tls_cert`/`tls_key` show
    this client's certificate when the server asks for one). Without TLS only loopback targets are
    allowed unless `insecure=True`, as for the C++ client. `token` is sent on every call as
    `authorization: Bearer TOKEN`. `timeout` (seconds) bounds list_models/get_model.
    """

    def __init__(self, target: str, *, token: Optional[str] = None,
                 tls_ca: Optional[str] = None, tls_cert: Optional[str] = None,
                 tls_key: Optional[str] = None, insecure: bool = False, timeout: float = 30.0):
        if not target:
            raise ValueError("target: the server address is empty, expected host:port")
        if (tls_cert is None) != (tls_key is None):
            raise ValueError("tls_cert and tls_key: give both or neither")
        if tls_cert is not None and tls_ca is None:
            raise ValueError("tls_cert: a client certificate needs tls_ca (the server's CA)")
        if token is not None and (not token or any(c in token for c in " \t\r\n")):
            raise ValueError("token: expected one token without spaces")
        self.target = target
        self.timeout = timeout
        self._metadata = (("authorization", "Bearer " + token),) if token else ()
        options = [("grpc.max_receive_message_length", 16 << 20)]
        if tls_ca is not None:
            credentials = grpc.ssl_channel_credentials(
                root_certificates=_read(tls_ca, "tls_ca"),
                private_key=_read(tls_key, "tls_key"),
                certificate_chain=_read(tls_cert, "tls_cert"))
            self._channel = grpc.secure_channel(target, credentials, options)
        else:
            if not insecure and not _is_loopback(target):
                raise ValueError("target %s is not a loopback address and no TLS is configured: "
                                 "give tls_ca (and tls_cert/tls_key), or insecure=True" % target)
            self._channel = grpc.insecure_channel(target, options)
        self._stub = pb_grpc.SynthesisServiceStub(self._channel)
        self._synthesize = self._channel.unary_stream(
            _SYNTHESIZE, request_serializer=pb.SynthesizeRequest.SerializeToString,
            response_deserializer=None)  # raw bytes: decoded by _wire without copies

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _unary(self, method, request):
        def attempt(left):
            return method(request, timeout=left, metadata=self._metadata)
        return _retry_unavailable(attempt, time.monotonic() + self.timeout)

    def list_models(self) -> List[ModelInfo]:
        """Every model version the coordinator serves (that the token may read)."""
        return [_model_info(m) for m in self._unary(self._stub.ListModels,
                                                     pb.ListModelsRequest()).models]

    def get_model(self, name: str) -> ModelInfo:
        """One model: "name" (its latest version) or "name@version"; NOT_FOUND when absent."""
        return _model_info(self._unary(self._stub.GetModel, pb.GetModelRequest(model=name)))

    def synthesize(self, model: str, num_transitions: int, seed: int = 0, *,
                   timeout: float = 3600.0, initial_states=None, initial_terminal=None,
                   **options) -> "Stream":
        """A Stream of exactly `num_transitions` synthetic transitions of `model`.

        `options` are SynthesisOptions fields: sampling_steps, ood_truncation, dis_m,
        noise_control, noises_per_state, states_per_job, rewards ("model" or "env"); unset ones
        take the server's defaults. `initial_states` ([rows, obs_dim] floats) replaces draws
        from the checkpoint's state pool. Nothing is sent until the stream is iterated.
        """
        unknown = sorted(set(options) - set(_OPTIONS))
        if unknown:
            raise TypeError("synthesize(): unknown option %s; expected one of %s"
                            % (", ".join(repr(u) for u in unknown), ", ".join(_OPTIONS)))
        request = pb.SynthesizeRequest(model=model, num_transitions=int(num_transitions),
                                       seed=int(seed))
        for key, value in options.items():
            if key == "rewards":
                if value not in _REWARDS:
                    raise ValueError("rewards: %r, expected %s" % (
                        value, " or ".join(repr(k) for k in _REWARDS)))
                value = _REWARDS[value]
            setattr(request.options, key, value)
        if initial_states is not None:
            states = np.ascontiguousarray(initial_states, dtype=np.float32)
            if states.ndim != 2:
                raise ValueError("initial_states: shape %s, expected [rows, obs_dim]"
                                 % (states.shape,))
            request.initial_states.rows, request.initial_states.obs_dim = states.shape
            request.initial_states.values.extend(states.ravel().tolist())
            if initial_terminal is not None:
                request.initial_states.terminal.extend(
                    bool(t) for t in np.asarray(initial_terminal).ravel())
        return Stream(self, request, timeout)


def _retry_unavailable(attempt, deadline, retry=None, on_retry=None):
    """Runs attempt(seconds left) until it returns, raises something other than a retryable
    grpc.RpcError (UNAVAILABLE, or what `retry` accepts), or the next wait would pass `deadline`;
    waits 100 ms doubling to 2 s. Raises RtdiffError with the last call's code and message."""
    wait = 0.1
    while True:
        left = deadline - time.monotonic()
        try:
            return attempt(max(left, 0.001))
        except grpc.RpcError as e:
            code = e.code()
            retryable = code == grpc.StatusCode.UNAVAILABLE or (retry is not None and retry(e))
            if not retryable or time.monotonic() + wait >= deadline:
                raise RtdiffError(code, e.details() or "") from None
            if on_retry is not None:
                on_retry(e)
            time.sleep(wait)
            wait = min(wait * 2, 2.0)


class Stream:
    """One Synthesize call's transitions, as an iterator of batches.

    Iterating yields dicts of numpy arrays (BATCH_KEYS: float32 observations [r, obs_dim],
    actions [r, action_dim], rewards [r], next_observations [r, obs_dim]; bool terminals and
    timeouts [r]), read-only views into the received messages, in stream order; together they
    are exactly `total` rows. `len(stream)` and `stream.total` are N (for a progress bar), and
    `summary` is set once the stream has ended. `cancel()`, leaving a `with` block, or an
    exception (Ctrl-C included) in the loop body cancels the call on the server. A stream can
    be iterated once.
    """

    def __init__(self, client: Client, request, timeout: float):
        self._client = client
        self._request = request
        self._timeout = timeout
        self.total = request.num_transitions
        self.received = 0
        self.summary: Optional[Summary] = None
        self.trajectories: List[Dict] = []  # the records of the rows yielded, stream-indexed
        self._call = None
        self._cancelled = False
        self._started = False

    def __len__(self) -> int:
        return self.total

    def __enter__(self) -> "Stream":
        return self

    def __exit__(self, *exc) -> None:
        if self.summary is None:
            self.cancel()

    def cancel(self) -> None:
        """Cancels the call on the server (its request is forgotten there); iteration stops."""
        self._cancelled = True
        if self._call is not None:
            self._call.cancel()

    def __iter__(self) -> Iterator[Dict[str, np.ndarray]]:
        if self._started:
            raise RuntimeError("a Stream can be iterated once")
        self._started = True
        return self._batches()

    def _batches(self):
        request = self._request
        deadline = time.monotonic() + self._timeout
        state = {"model": "", "job": -1, "job_first": 0, "dims": None, "resumes": 0}
        wait = 0.1
        while True:
            if state["job"] >= 0:  # resume where the interrupted stream was
                request = pb.SynthesizeRequest()
                request.CopyFrom(self._request)
                request.model = state["model"]
                request.resume.job = state["job"]
                request.resume.stream_offset = state["job_first"]
            try:
                summary = yield from self._attempt(request, deadline, state)
            except grpc.RpcError as e:
                code = e.code()
                if self._cancelled:
                    return  # cancel(): the iteration ends, `summary` stays None
                retryable = code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED)
                if not retryable or time.monotonic() + wait >= deadline:
                    raise RtdiffError(code, e.details() or "") from None
                state["resumes"] += 1
                time.sleep(wait)
                wait = min(wait * 2, 2.0)
                continue
            summary.resumes = state["resumes"]
            if state["resumes"] > 0:
                # The server's counts cover only the last attempt, which re-sent part of a job:
                # the client's own over the rows it yielded are the stream's.
                summary.trajectories = len(self.trajectories)
                summary.truncated_trajectories = sum(
                    1 for t in self.trajectories if t["cut_distance"] >= 0)
                histogram = [0] * (1 + max((t["length"] for t in self.trajectories), default=0))
                for t in self.trajectories:
                    histogram[t["length"]] += 1
                summary.length_histogram = histogram
                if request.HasField("resume"):
                    summary.jobs += request.resume.job
            self.summary = summary
            return

    def _attempt(self, request, deadline, state):
        """One call, continuing `state`; yields the new rows' batches, returns the summary.
        grpc.RpcError propagates (the caller decides whether to resume)."""
        call = self._client._synthesize(request, timeout=max(deadline - time.monotonic(), 0.001),
                                        metadata=self._client._metadata)
        self._call = call
        if self._cancelled:
            call.cancel()
        position = request.resume.stream_offset if request.HasField("resume") else 0
        first = True
        summary = None
        try:
            for message in call:
                kind, payload = _decode(message)
                if summary is not None:
                    raise self._data_loss("the server sent data after the summary")
                if kind == "summary":
                    s = pb.SynthesisSummary.FromString(payload)
                    summary = Summary(s.transitions, s.trajectories, s.jobs, s.jobs_retried,
                                      s.truncated_trajectories, list(s.length_histogram),
                                      s.wall_seconds, s.model)
                    continue
                b = payload
                if first:
                    if not state["model"]:
                        state["model"] = b["model"]
                    elif b["model"] and b["model"] != state["model"]:
                        raise self._data_loss("the resumed stream is of %s, the interrupted one "
                                              "of %s" % (b["model"], state["model"]))
                    first = False
                rows = self._check_batch(b, position, state)
                state["job"], state["job_first"] = b["job"], b["job_first_transition"]
                start = position
                position += rows
                if position <= self.received:
                    continue  # sent before the interruption
                skip = self.received - start if start < self.received else 0
                if position - start - skip > self.total - self.received:
                    raise self._data_loss("the server sent more than the %d transitions asked "
                                          "for (%d so far)" % (self.total, position))
                batch = _batch_arrays(b, rows, state["dims"], skip)
                self.trajectories.extend(t for t in b["trajectories"]
                                         if t["first_transition"] >= self.received)
                self.received = position
                yield batch
        except BaseException:
            call.cancel()  # an error, Ctrl-C or the consumer closing the generator
            raise
        if summary is None:
            raise self._data_loss("the stream ended without a summary")
        if self.received != self.total or summary.transitions != self.received:
            raise self._data_loss("received %d transitions, asked for %d; summary says %d"
                                  % (self.received, self.total, summary.transitions))
        return summary

    def _check_batch(self, b, position, state):
        rows, obs_dim, action_dim = b["rows"], b["obs_dim"], b["action_dim"]
        if state["dims"] is None:
            state["dims"] = (obs_dim, action_dim)
        elif state["dims"] != (obs_dim, action_dim):
            raise self._data_loss("dims changed mid-stream: (%d, %d) after (%d, %d)"
                                  % ((obs_dim, action_dim) + state["dims"]))
        if b["first_transition"] != position:
            raise self._data_loss("a batch starts at %d, expected %d"
                                  % (b["first_transition"], position))
        expected = {"observations": rows * obs_dim, "actions": rows * action_dim,
                    "rewards": rows, "next_observations": rows * obs_dim, "terminals": rows,
                    "timeouts": rows}
        for key, n in expected.items():
            if b[key].size != n:
                raise self._data_loss("a batch of %d rows has %d %s values, expected %d"
                                      % (rows, b[key].size, key, n))
        return rows

    @staticmethod
    def _data_loss(message):
        return RtdiffError(grpc.StatusCode.DATA_LOSS, "malformed stream: " + message)

    def to_numpy(self) -> Dict[str, np.ndarray]:
        """Reads the rest of the stream and returns every row of it in one dict of arrays
        (BATCH_KEYS, writable copies)."""
        parts = {k: [] for k in BATCH_KEYS}
        for batch in self:
            for k in BATCH_KEYS:
                parts[k].append(batch[k])
        if not parts["rewards"]:  # cancelled before the first batch
            raise RtdiffError(grpc.StatusCode.CANCELLED, "the stream was cancelled")
        return {k: np.concatenate(parts[k]) for k in BATCH_KEYS}

    def save_npz(self, path: str) -> Dict[str, np.ndarray]:
        """Reads the rest of the stream into `path` in SynthER's layout (rtdiff.files)."""
        from rtdiff import files
        data = self.to_numpy()
        files.save_npz(path, data)
        return data

    def save_hdf5(self, path: str, env_name: str = "") -> Dict[str, np.ndarray]:
        """Reads the rest of the stream into `path` in D4RL's HDF5 layout (rtdiff.files)."""
        from rtdiff import files
        data = self.to_numpy()
        files.save_hdf5(path, data, env_name=env_name)
        return data

    def save_minari(self, path: str, dataset_id: str, env_name: str = "") -> Dict[str, np.ndarray]:
        """Reads the rest of the stream into the Minari dataset directory `path`, one episode per
        trajectory with its record as episode attributes (rtdiff.files.save_minari)."""
        from rtdiff import files
        data = self.to_numpy()
        files.save_minari(path, data, dataset_id, env_name=env_name,
                          trajectories=self.trajectories)
        return data


def _decode(message: bytes):
    try:
        return _wire.decode_response(message)
    except _wire.WireError as e:
        raise RtdiffError(grpc.StatusCode.DATA_LOSS, "malformed stream: %s" % e) from None


def _batch_arrays(b, rows, dims, skip):
    obs_dim, action_dim = dims
    batch = {
        "observations": b["observations"].reshape(rows, obs_dim),
        "actions": b["actions"].reshape(rows, action_dim),
        "rewards": b["rewards"],
        "next_observations": b["next_observations"].reshape(rows, obs_dim),
        "terminals": b["terminals"].view(np.bool_),
        "timeouts": b["timeouts"].view(np.bool_),
    }
    for flags in ("terminals", "timeouts"):
        if rows and batch[flags].view(np.uint8).max() > 1:
            raise RtdiffError(grpc.StatusCode.DATA_LOSS, "malformed stream: a %s flag other "
                              "than 0 or 1" % flags)
    if skip:
        batch = {k: v[skip:] for k, v in batch.items()}
    return batch
