"""`forestboard scenario NAME`: generate a benchmark scenario and show its Table-2 counts, as a table, as JSON, or
as a map drawn to a PNG (terrain, zones, stations, known and hidden obstacles, robot starts)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from forestboard.errors import UserError
from sim2d import NAMES, Scenario, Sim2dError, counts, generate


def register(subparsers: Any) -> None:
    """Add the `scenario` subcommand."""
    p = subparsers.add_parser("scenario", help="generate a benchmark scenario and print its counts")
    p.add_argument("name", help=f"one of: {', '.join(NAMES)}")
    p.add_argument("--seed", type=int, default=42, help="non-negative integer seed (default 42)")
    p.add_argument("--stress", type=float, default=0.0, help="disturbance/contention knob in [0, 1] (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--png", metavar="FILE", help="draw the map to FILE (a .png name in an existing folder)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Generate, then print counts and optionally draw the map."""
    if args.name not in NAMES:
        raise UserError(f"unknown scenario {args.name!r}; valid names: {', '.join(NAMES)}")
    if args.seed < 0:
        raise UserError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.png:
        check_png_path(args.png)
    try:
        scn = generate(args.name, args.seed, args.stress)
    except Sim2dError as err:
        raise UserError(str(err)) from None
    c = counts(scn)
    row: dict[str, Any] = {
        "scenario": c.scenario,
        "seed": c.seed,
        "robots": c.robots,
        "robot_ids": list(c.robot_ids),
        "executable_nodes": c.executable_nodes,
        "unknown_fraction": round(c.unknown_fraction, 4),
        "trees": c.trees,
        "cross_tree_dependencies": c.cross_tree_dependencies,
        "resources": c.resources,
        "faults": c.faults,
    }
    if args.json:
        print(json.dumps(row))
    else:
        print(f"scenario {c.scenario}  seed {c.seed}  stress {args.stress:g}")
        for label, value in (
            ("robots", c.robots),
            ("executable nodes", c.executable_nodes),
            ("unknown share", f"{c.unknown_fraction:.1%} ({c.unknown_nodes} nodes)"),
            ("trees", c.trees),
            ("cross-tree dependencies", c.cross_tree_dependencies),
            ("resources (non-shareable)", c.resources),
            ("scheduled faults", c.faults),
        ):
            print(f"  {label:<27}{value}")
    if args.png:
        draw(scn, args.png)
    return 0


def check_png_path(path: str) -> None:
    """A path a PNG can be written to, checked before any work: a .png file name in an existing folder."""
    target = Path(path)
    if target.is_dir():
        raise UserError(f"--png {path}: is a folder; give a file name such as {target / 'map.png'}")
    if target.suffix.lower() != ".png":
        raise UserError(f"--png {path}: the file name must end in .png")
    folder = target.parent
    if not folder.is_dir():
        raise UserError(f"--png {path}: no such folder {str(folder)!r}")
    if not os.access(folder, os.W_OK):
        raise UserError(f"--png {path}: folder {str(folder)!r} is not writable")


def draw(scn: Scenario, path: str) -> None:
    """Draw the scenario map to a PNG file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 11 * scn.height_m / scn.width_m + 0.8), dpi=110)
    mu = scn.truth.terrain.mu_e
    im = ax.imshow(mu, origin="lower", extent=(0, scn.width_m, 0, scn.height_m), cmap="YlOrBr", alpha=0.85)
    fig.colorbar(im, ax=ax, fraction=0.035, pad=0.02, label="true terrain energy cost mu_E (J/m)")
    unsurveyed = scn.surveyed < 0.5
    import numpy as np

    veil = np.zeros((*unsurveyed.shape, 4))
    veil[unsurveyed] = (0.35, 0.35, 0.45, 0.30)
    ax.imshow(veil, origin="lower", extent=(0, scn.width_m, 0, scn.height_m))
    colours = {"lane": "#4c9be8", "kitting": "#2ca02c", "assembly": "#9467bd", "inspection": "#17becf",
               "rework": "#d62728", "dock": "#8c564b", "storage": "#7f7f7f", "charging": "#e377c2",
               "depot": "#1f77b4", "site": "#2ca02c", "base": "#e377c2"}
    for z in scn.zones:
        col = colours.get(z.kind, "#333333")
        r = z.rect
        ax.add_patch(mpatches.Rectangle((r.x0, r.y0), r.x1 - r.x0, r.y1 - r.y0, fill=True, alpha=0.25, color=col))
        ax.add_patch(mpatches.Rectangle((r.x0, r.y0), r.x1 - r.x0, r.y1 - r.y0, fill=False, lw=1.4, ec=col))
        ax.text(r.x0 + 0.3, r.y1 - 0.3, z.id, fontsize=7, va="top", color="black")
    for o in scn.obstacles:
        r = o.rect
        ax.add_patch(mpatches.Rectangle((r.x0, r.y0), r.x1 - r.x0, r.y1 - r.y0, color="#222222"))
    for o in scn.truth.hidden_obstacles:
        r = o.rect
        ax.add_patch(mpatches.Rectangle((r.x0, r.y0), r.x1 - r.x0, r.y1 - r.y0, fill=False, lw=1.6, ec="red", ls="--"))
    for f in scn.faults:
        if f.rect is not None:
            r = f.rect
            ax.add_patch(mpatches.Rectangle((r.x0, r.y0), r.x1 - r.x0, r.y1 - r.y0, fill=False, lw=1.0,
                                            ec="magenta", ls=":"))
    sites = [t.site for t in scn.tasks if t.kind == "executable" and t.site is not None and t.grounded_at_start]
    usites = [t.site for t in scn.tasks if t.kind == "executable" and t.site is not None and not t.grounded_at_start]
    if sites:
        ax.scatter([p[0] for p in sites], [p[1] for p in sites], s=10, c="#2ca02c", marker="o", zorder=3)
    if usites:
        ax.scatter([p[0] for p in usites], [p[1] for p in usites], s=14, c="orange", marker="x", zorder=3)
    ax.scatter([s.pos[0] for s in scn.stations], [s.pos[1] for s in scn.stations], s=40, c="white",
               edgecolors="black", marker="s", zorder=4)
    ax.scatter([r.start[0] for r in scn.robots], [r.start[1] for r in scn.robots], s=45, c="#1f3cff",
               marker="^", zorder=5)
    for r in scn.robots:
        ax.annotate(r.id, r.start, fontsize=6, xytext=(2, 3), textcoords="offset points")
    handles = [
        mpatches.Patch(color="#222222", label="known obstacle"),
        mpatches.Patch(fill=False, ec="red", ls="--", label="hidden obstacle (truth)"),
        mpatches.Patch(fill=False, ec="magenta", ls=":", label="scheduled path block / hazard"),
        mpatches.Patch(color=(0.35, 0.35, 0.45, 0.30), label="unsurveyed (prior is wrong)"),
        plt.Line2D([], [], ls="", marker="^", color="#1f3cff", label="robot start"),
        plt.Line2D([], [], ls="", marker="s", mfc="white", mec="black", label="station"),
        plt.Line2D([], [], ls="", marker="o", color="#2ca02c", label="grounded task site"),
        plt.Line2D([], [], ls="", marker="x", color="orange", label="ungrounded task site (prior)"),
    ]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=4, fontsize=8, frameon=False)
    c = counts(scn)
    ax.set_title(f"{scn.name} seed {scn.seed}: {c.robots} robots, {c.executable_nodes} executable nodes, "
                 f"{c.unknown_fraction:.0%} unknown, {c.faults} faults", fontsize=10)
    ax.set_xlim(0, scn.width_m)
    ax.set_ylim(0, scn.height_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
