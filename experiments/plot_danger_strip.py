#!/usr/bin/python3
"""Draws forward vs reverse synthesized trajectories on the danger-strip task (docs/illustrative.md).

Run by experiments/illustrative_danger_strip.sh with Debian's /usr/bin/python3 (python3-matplotlib,
python3-h5py). One column per direction, one row per detector setting; each panel shows the arena
(danger strip, goal, start region, the uncovered gap), the dataset's states, and a fixed random
sample of synthesized trajectories drawn as arrows coloured by transition type (from
`rtdiff illustrate in2out --csv`). The geometry constants mirror common/env/danger_strip_env.h.

  plot_danger_strip.py --data D.hdf5 --out F.png --panel LABEL SYNTH.hdf5 TYPES.csv COUNTS.json ...
"""
import argparse
import csv
import json

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.patches as patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ARENA = 10.0
START = (0.5, 1.5, 0.5, 1.5)
GOAL, GOAL_RADIUS = (1.5, 7.0), 0.5
STRIP = (0.0, 6.0, 4.5, 5.5)
GAP = (0.0, 7.5, 2.5, 6.5)  # open on the corridor sides
TYPE_COLOURS = {"in2in": "#1f77b4", "out2in": "#2ca02c", "out2out": "#ff7f0e", "in2out": "#d62728"}
TYPE_LABELS = {"in2in": "In2In", "in2out": "In2Out", "out2in": "Out2In", "out2out": "Out2Out"}


def trajectories(f):
    ends = np.flatnonzero((f["terminals"][:] > 0) | (f["timeouts"][:] > 0))
    begins = np.concatenate([[0], ends[:-1] + 1])
    return list(zip(begins, ends + 1))


def draw_arena(ax, data_obs):
    ax.set_xlim(-0.2, ARENA + 0.2)
    ax.set_ylim(-0.2, ARENA + 0.2)
    ax.set_aspect("equal")
    ax.add_patch(patches.Rectangle((0, 0), ARENA, ARENA, fill=False, lw=1.2, color="black"))
    ax.add_patch(patches.Rectangle((GAP[0], GAP[2]), GAP[1] - GAP[0], GAP[3] - GAP[2],
                                   fill=False, ls=":", lw=1.0, color="0.4"))
    ax.text(4.5, 3.2, "uncovered gap", ha="center", fontsize=8, color="0.35")
    ax.add_patch(patches.Rectangle((STRIP[0], STRIP[2]), STRIP[1] - STRIP[0], STRIP[3] - STRIP[2],
                                   color="#e34a33", alpha=0.35, hatch="//", lw=0))
    ax.text(3.0, 5.0, "danger −10", ha="center", va="center", fontsize=8, color="#99000d")
    ax.add_patch(patches.Circle(GOAL, GOAL_RADIUS, color="#31a354", alpha=0.6))
    ax.text(GOAL[0] + 0.7, GOAL[1] + 0.6, "goal", fontsize=8, color="#006d2c")
    ax.add_patch(patches.Rectangle((START[0], START[2]), START[1] - START[0], START[3] - START[2],
                                   color="#3182bd", alpha=0.5))
    ax.text(START[1] + 0.1, START[2] - 0.45, "start", fontsize=8, color="#08519c")
    ax.scatter(data_obs[:, 0], data_obs[:, 1], s=1, color="0.75", alpha=0.5, lw=0, zorder=1)
    ax.set_xticks([0, 2.5, 5, 7.5, 10])
    ax.set_yticks([0, 2.5, 5, 7.5, 10])
    ax.tick_params(labelsize=7)


def draw_panel(ax, label, synth_path, types_path, counts_path, data_obs, per_panel, seed):
    draw_arena(ax, data_obs)
    with open(types_path) as fh:
        types = np.array([row["type"] for row in csv.DictReader(fh)])
    with open(counts_path) as fh:
        counts = json.load(fh)
    with h5py.File(synth_path, "r") as f:
        obs, nxt = f["observations"][:], f["next_observations"][:]
        spans = trajectories(f)
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(spans), size=min(per_panel, len(spans)), replace=False)
    for k in chosen:
        b, e = spans[k]
        for kind, colour in TYPE_COLOURS.items():
            rows = np.arange(b, e)[types[b:e] == kind]
            if rows.size == 0:
                continue
            d = nxt[rows] - obs[rows]
            ax.quiver(obs[rows, 0], obs[rows, 1], d[:, 0], d[:, 1], color=colour,
                      angles="xy", scale_units="xy", scale=1, width=0.004, headwidth=4,
                      headlength=4, alpha=0.85, zorder=3 if kind == "in2out" else 2)
    ax.set_title("%s\nIn2Out %d (%.1f%%) · strip entries %d · gap entries %d" % (
        label, counts["in2out"], 100 * counts["in2out_fraction"], counts["danger_entries"],
        counts["gap_entries"]), fontsize=9)


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--data", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--panel", nargs=4, action="append", required=True,
                   metavar=("LABEL", "SYNTH", "TYPES_CSV", "COUNTS_JSON"))
    p.add_argument("--columns", type=int, default=2)
    p.add_argument("--trajectories", type=int, default=60, help="trajectories drawn per panel")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--title", default="")
    a = p.parse_args()
    with h5py.File(a.data, "r") as f:
        data_obs = f["observations"][:]
    rows = (len(a.panel) + a.columns - 1) // a.columns
    fig, axes = plt.subplots(rows, a.columns, figsize=(5.2 * a.columns, 5.4 * rows), squeeze=False)
    for i, (label, synth, types, counts) in enumerate(a.panel):
        draw_panel(axes[i // a.columns][i % a.columns], label, synth, types, counts, data_obs,
                   a.trajectories, a.seed + i)
    for j in range(len(a.panel), rows * a.columns):
        axes[j // a.columns][j % a.columns].axis("off")
    handles = [patches.Patch(color=c, label=TYPE_LABELS[k]) for k, c in TYPE_COLOURS.items()]
    handles.append(patches.Patch(color="0.75", label="dataset states"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9,
               frameon=False)
    if a.title:
        fig.suptitle(a.title, fontsize=10)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97 if a.title else 1))
    fig.savefig(a.out, dpi=90, pil_kwargs={"optimize": True})
    print("wrote %s" % a.out)


if __name__ == "__main__":
    main()
