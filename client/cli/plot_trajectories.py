#!/usr/bin/python3
"""Draws synthesized trajectories over the maze map, for `rtdiff analyze --plot`.

Usage: plot_trajectories.py PAYLOAD.json OUT.png

PAYLOAD (written by client/cli/analyze_command.cc):
  title         str
  env_name      str
  direction     "reverse" | "forward" | "transition"
  layout        null (unknown env: no walls) or
                {rows, cols, walls: [[r, c], ...], goal: [r, c], cell_origin: float}
                where cell (r, c) covers observation x in [r + cell_origin, r + cell_origin + 1)
                and y in [c + cell_origin, c + cell_origin + 1)
  coverage      {x: [...], y: [...]}: dataset positions (observation x, y)
  trajectories  [{points: [[x, y], ...] in time order, s0: index of the conditioning state or
                null}]

The map is drawn as the layout string reads: observation y (the column) to the right,
observation x (the row) downwards. Writes OUT.png only (PNG); exits 3 when matplotlib cannot be
imported, 2 on a bad payload.
"""

import json
import sys

EXIT_BAD_INPUT = 2
EXIT_NO_MATPLOTLIB = 3


def main(argv):
    if len(argv) != 3:
        print("usage: plot_trajectories.py PAYLOAD.json OUT.png", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.colors import LogNorm
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch, Rectangle
    except ImportError as e:
        print(f"plot_trajectories.py: cannot import matplotlib: {e}", file=sys.stderr)
        return EXIT_NO_MATPLOTLIB
    try:
        with open(argv[1]) as f:
            payload = json.load(f)
        layout = payload.get("layout")
        coverage = payload["coverage"]
        trajectories = payload["trajectories"]
    except (OSError, ValueError, KeyError) as e:
        print(f"plot_trajectories.py: bad payload {argv[1]}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT

    fig, ax = plt.subplots(figsize=(8, 8) if layout is None else
                           (2.0 + 1.4 * layout["cols"], 1.6 + 1.4 * layout["rows"]))
    handles = []

    if layout is not None:
        o = layout["cell_origin"]
        for r, c in layout["walls"]:
            ax.add_patch(Rectangle((c + o, r + o), 1.0, 1.0, facecolor="#3b3b3b",
                                   edgecolor="#3b3b3b", zorder=1))
        gr, gc = layout["goal"]
        ax.add_patch(Rectangle((gc + o, gr + o), 1.0, 1.0, facecolor="none",
                               edgecolor="#2a9d8f", linewidth=2, linestyle="--", zorder=2))
        handles.append(Patch(facecolor="#3b3b3b", label="wall"))
        handles.append(Patch(facecolor="none", edgecolor="#2a9d8f", linestyle="--",
                             label="goal cell"))

    xs, ys = coverage["x"], coverage["y"]
    if xs:
        if layout is not None:
            extent = [[o, layout["cols"] + o], [o, layout["rows"] + o]]
            bins = [max(1, 20 * layout["cols"]), max(1, 20 * layout["rows"])]
        else:
            extent, bins = None, 80
        ax.hist2d(ys, xs, bins=bins, range=extent, cmap="Blues", cmin=1, norm=LogNorm(),
                  alpha=0.75, zorder=0)
        handles.append(Patch(facecolor="#9ecae1", label=f"dataset coverage ({len(xs)} states)"))
    # Limits last (hist2d sets its own): row 0 at the top, as the layout string reads.
    if layout is not None:
        ax.set_xlim(o, layout["cols"] + o)
        ax.set_ylim(layout["rows"] + o, o)
    else:
        ax.invert_yaxis()

    x_lo, x_hi = sorted(ax.get_xlim())
    y_lo, y_hi = sorted(ax.get_ylim())

    def inside(x, y):  # on the map (without a map, the view grows to fit everything)
        return layout is None or (x_lo <= x <= x_hi and y_lo <= y <= y_hi)

    cmap = plt.get_cmap("tab20")
    for i, t in enumerate(trajectories):
        pts = t["points"]
        if len(pts) < 2:
            continue
        colour = cmap(i % 20)
        px = [p[1] for p in pts]  # horizontal: observation y
        py = [p[0] for p in pts]  # vertical: observation x
        ax.plot(px, py, "-", color=colour, linewidth=1.4, alpha=0.9, zorder=3)
        ax.plot(px[0], py[0], "o", color=colour, markersize=3, zorder=4)
        # Arrowheads at segment midpoints show the direction of time (at most three per
        # trajectory, spread along it), clear of the markers at the ends. Each is a short arrow
        # around the midpoint, drawn only when that lies on the map.
        segments = len(pts) - 1
        for k in sorted({0, segments // 2, segments - 1} if segments > 2 else range(segments)):
            x0, y0, x1, y1 = px[k], py[k], px[k + 1], py[k + 1]
            mx, my = (x0 + x1) / 2, (y0 + y1) / 2
            if (x0, y0) == (x1, y1) or not inside(mx, my):
                continue
            dx, dy = 0.02 * (x1 - x0), 0.02 * (y1 - y0)
            arrow = ax.annotate("", xy=(mx + dx, my + dy), xytext=(mx - dx, my - dy),
                                arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.2,
                                                mutation_scale=13, shrinkA=0, shrinkB=0),
                                zorder=5)
            arrow.set_in_layout(False)
        s0 = t.get("s0")
        if s0 is not None and 0 <= s0 < len(pts):
            ax.plot(px[s0], py[s0], "*", color=colour, markeredgecolor="black",
                    markeredgewidth=0.6, markersize=12, zorder=6)

    handles.append(Line2D([], [], color="#555555", marker="o", markersize=3,
                          label="synthetic trajectory (start, arrows: time)"))
    if any(t.get("s0") is not None for t in trajectories):
        handles.append(Line2D([], [], linestyle="none", marker="*", color="#777777",
                              markeredgecolor="black", markersize=12,
                              label="s0 (conditioning state)"))
    ax.set_aspect("equal")
    ax.set_xlabel("observation y (column)")
    ax.set_ylabel("observation x (row)")
    ax.set_title(payload.get("title", ""), fontsize=10)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2,
              fontsize=8, frameon=False)
    fig.tight_layout()
    try:
        fig.savefig(argv[2], format="png", dpi=120)
    except OSError as e:
        print(f"plot_trajectories.py: cannot write {argv[2]}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
