#!/usr/bin/python3
"""The Python client's side of `rtdiff bench service --python DIR`: one Synthesize request read
with rtdiff.Client into a numpy replay buffer (1M rows, a ring: every batch is copied in as a
trainer would), timed in this process. Prints one JSON object.

    PYTHONPATH=DIR /usr/bin/python3 client/bench/python_stream.py TARGET MODEL N SEED
"""
import json
import resource
import sys
import time

import numpy as np

import rtdiff


def cpu_seconds():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main():
    target, model, n, seed = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    capacity = 1 << 20
    client = rtdiff.Client(target)
    info = client.get_model(model)
    buffer = {
        "observations": np.zeros((capacity, info.obs_dim), np.float32),
        "actions": np.zeros((capacity, info.action_dim), np.float32),
        "rewards": np.zeros(capacity, np.float32),
        "next_observations": np.zeros((capacity, info.obs_dim), np.float32),
        "terminals": np.zeros(capacity, bool),
        "timeouts": np.zeros(capacity, bool),
    }
    received = batches = 0
    stream = client.synthesize(model, n, seed=seed, sampling_steps=1, ood_truncation=False,
                               states_per_job=512, noise_control=False, timeout=3600)
    cpu = cpu_seconds()
    start = time.monotonic()
    for batch in stream:
        rows = len(batch["rewards"])
        at = received % capacity
        first = min(rows, capacity - at)
        for key, dst in buffer.items():
            dst[at:at + first] = batch[key][:first]
            if first < rows:
                dst[:rows - first] = batch[key][first:]
        received += rows
        batches += 1
    seconds = time.monotonic() - start
    assert received == n and stream.summary.transitions == n
    print(json.dumps({"transitions": received, "seconds": seconds, "messages": batches,
                      "transitions_per_s": received / seconds,
                      "cpu_seconds": cpu_seconds() - cpu}))


if __name__ == "__main__":
    main()
