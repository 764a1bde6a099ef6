"""The zero-copy decoder (rtdiff/_wire.py) against protobuf's parser, on real and edge-case
messages."""
import numpy as np
import pytest

from rtdiff import _wire
from rtdiff.v1 import synthesis_pb2 as pb


def _response(rows=3, obs_dim=4, action_dim=2, packed=True):
    b = pb.TransitionBatch(first_transition=10, rows=rows, obs_dim=obs_dim, action_dim=action_dim,
                           job=2, job_first_transition=8, model="tiny@1")
    rng = np.random.default_rng(0)
    b.observations.extend(rng.standard_normal(rows * obs_dim).astype(np.float32).tolist())
    b.actions.extend(rng.standard_normal(rows * action_dim).astype(np.float32).tolist())
    b.rewards.extend([-1.5, 0.0, 3.25][:rows])
    b.next_observations.extend(rng.standard_normal(rows * obs_dim).astype(np.float32).tolist())
    b.terminals = bytes([0, 1, 0][:rows])
    b.timeouts = bytes([1, 0, 0][:rows])
    b.trajectories.add(job=2, job_seed=2**63 + 5, state_index=1, noise_index=3, length=2,
                       first_transition=10, cut_distance=1.75)
    b.trajectories.add(job=2, length=1, first_transition=12, cut_distance=-1)
    return pb.SynthesizeResponse(batch=b)


def test_a_batch_decodes_to_what_protobuf_parses():
    message = _response()
    kind, b = _wire.decode_response(message.SerializeToString())
    want = message.batch
    assert kind == "batch"
    for key in ("first_transition", "rows", "obs_dim", "action_dim", "job",
                "job_first_transition", "model"):
        assert b[key] == getattr(want, key), key
    for key in ("observations", "actions", "rewards", "next_observations"):
        assert b[key].dtype == np.float32
        assert b[key].tobytes() == np.array(getattr(want, key), np.float32).tobytes(), key
    assert b["terminals"].tobytes() == want.terminals and b["timeouts"].tobytes() == want.timeouts
    assert b["trajectories"][0] == {"job": 2, "job_seed": 2**63 + 5, "state_index": 1,
                                    "noise_index": 3, "length": 2, "first_transition": 10,
                                    "cut_distance": 1.75}
    assert b["trajectories"][1]["cut_distance"] == -1.0


def test_a_summary_is_handed_back_as_its_bytes():
    summary = pb.SynthesisSummary(transitions=5, trajectories=2, model="tiny@1",
                                  length_histogram=[0, 1, 1])
    kind, raw = _wire.decode_response(pb.SynthesizeResponse(summary=summary).SerializeToString())
    assert kind == "summary" and pb.SynthesisSummary.FromString(raw) == summary


def test_unpacked_floats_and_unknown_fields_are_accepted():
    # Protobuf parsers must accept a repeated float written unpacked (one fixed32 per value).
    values = np.array([1.5, -2.0], np.float32)
    inner = b"".join(b"\x3d" + v.tobytes() for v in values)  # field 7, wire type 5
    inner += b"\xa8\x06\x01"  # unknown field 101, varint
    message = b"\x0a" + bytes([len(inner)]) + inner
    kind, b = _wire.decode_response(message)
    assert kind == "batch" and b["rewards"].tolist() == [1.5, -2.0]


@pytest.mark.parametrize("cut", [1, 5, 17, 40])
def test_a_truncated_message_is_a_wire_error(cut):
    data = _response().SerializeToString()
    with pytest.raises(_wire.WireError):
        _wire.decode_response(data[:cut])


def test_an_empty_message_is_a_wire_error():
    with pytest.raises(_wire.WireError, match="neither a batch nor a summary"):
        _wire.decode_response(b"")
