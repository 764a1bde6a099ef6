"""Synthetic transitions on disk: SynthER's .npz and D4RL's HDF5 layout.

SynthER's layout (what its diffusion samples are exchanged as): one .npz with the five arrays
observations [N, obs_dim], actions [N, action_dim], rewards [N], next_observations [N, obs_dim]
and terminals [N], all float32 in raw environment units, terminals 0.0 or 1.0. `rtdiff
synthesize --out F.npz` writes the same; `rtdiff agent train --synthetic F.npz` reads it.

D4RL's layout: the keys of common/data/d4rl_hdf5.h (rewards [N] float32, terminals and timeouts
as h5py bools), readable by `rtdiff` wherever it takes a dataset.

Both writes are atomic: a temporary file in the same directory, renamed over `path`.
"""
from __future__ import annotations

import os
from typing import Dict

import numpy as np

NPZ_KEYS = ("observations", "actions", "rewards", "next_observations", "terminals")


def _check(data: Dict[str, np.ndarray]) -> int:
    n = len(data["rewards"])
    for key in NPZ_KEYS:
        if key not in data:
            raise ValueError("missing key %r" % key)
        if len(data[key]) != n:
            raise ValueError("key %r has %d rows, rewards has %d" % (key, len(data[key]), n))
    return n


def _atomic(path: str, write) -> None:
    tmp = "%s.tmp.%d" % (path, os.getpid())
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def save_npz(path: str, data: Dict[str, np.ndarray]) -> None:
    """Writes `data` (BATCH_KEYS arrays) to `path` in SynthER's layout (compressed)."""
    if not path.endswith(".npz"):
        raise ValueError("%s: an npz file name must end in .npz" % path)
    _check(data)
    arrays = {k: np.asarray(data[k], dtype=np.float32) for k in NPZ_KEYS}

    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
    _atomic(path, write)


def load_npz(path: str) -> Dict[str, np.ndarray]:
    """Reads a SynthER-layout .npz (float32 arrays; terminals returned as bool)."""
    with np.load(path) as z:
        missing = [k for k in NPZ_KEYS if k not in z.files]
        if missing:
            raise ValueError("%s: missing key(s) %s, expected %s"
                             % (path, ", ".join(missing), ", ".join(NPZ_KEYS)))
        out = {k: np.asarray(z[k], dtype=np.float32) for k in NPZ_KEYS}
    _check(out)
    out["terminals"] = out["terminals"] > 0.5
    return out


def save_hdf5(path: str, data: Dict[str, np.ndarray], env_name: str = "") -> None:
    """Writes `data` to `path` in D4RL's layout with h5py (python3-h5py)."""
    import h5py
    n = _check(data)

    def write(tmp):
        with h5py.File(tmp, "w") as f:
            for key in ("observations", "actions", "rewards", "next_observations"):
                f.create_dataset(key, data=np.asarray(data[key], np.float32), compression="gzip",
                                 compression_opts=4, shuffle=True)
            for key in ("terminals", "timeouts"):
                flags = data.get(key, np.zeros(n, bool))
                f.create_dataset(key, data=np.asarray(flags).astype(bool))
            if env_name:
                f.attrs["env_name"] = env_name
    _atomic(path, write)
