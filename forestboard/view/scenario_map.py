"""The map of a generated scenario (`forestboard scenario NAME --png FILE`), drawn before any mission runs:
the true terrain cost under a veil where the site is unsurveyed (the prior there is wrong), the zones, the
known obstacles and, dashed, the hidden ones only the truth holds, the scheduled path blocks and hazards, the
task sites (grounded at start or not), the stations and the robots' starts. matplotlib is imported with this
module, which the command loads only when a map is asked for."""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches as mpatches
import matplotlib.pyplot as plt
from matplotlib.lines import Line2D
import numpy as np

from sim2d import Scenario, counts
from sim2d.scenario import Rect

ZONE_COLOURS = {"lane": "#4c9be8", "kitting": "#2ca02c", "assembly": "#9467bd", "inspection": "#17becf",
                "rework": "#d62728", "dock": "#8c564b", "storage": "#7f7f7f", "charging": "#e377c2",
                "depot": "#1f77b4", "site": "#2ca02c", "base": "#e377c2"}
UNSURVEYED = (0.35, 0.35, 0.45, 0.30)


def draw(scn: Scenario, path: str) -> None:
    """Draw the map of `scn` to the PNG file `path`."""
    fig, ax = plt.subplots(figsize=(11, 11 * scn.height_m / scn.width_m + 0.8), dpi=110)
    _terrain(fig, ax, scn)
    _zones_and_obstacles(ax, scn)
    _sites_stations_robots(ax, scn)
    _legend(ax)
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


def _terrain(fig: Any, ax: Any, scn: Scenario) -> None:
    """The true terrain energy cost, veiled where the site is unsurveyed."""
    extent = (0, scn.width_m, 0, scn.height_m)
    im = ax.imshow(scn.truth.terrain.mu_e, origin="lower", extent=extent, cmap="YlOrBr", alpha=0.85)
    fig.colorbar(im, ax=ax, fraction=0.035, pad=0.02, label="true terrain energy cost mu_E (J/m)")
    unsurveyed = scn.surveyed < 0.5
    veil = np.zeros((*unsurveyed.shape, 4))
    veil[unsurveyed] = UNSURVEYED
    ax.imshow(veil, origin="lower", extent=extent)


def _box(r: Rect, **style: Any) -> mpatches.Rectangle:
    """A rectangle patch covering `r`."""
    return mpatches.Rectangle((r.x0, r.y0), r.x1 - r.x0, r.y1 - r.y0, **style)


def _zones_and_obstacles(ax: Any, scn: Scenario) -> None:
    """The zones (tinted, outlined, named), known and hidden obstacles, scheduled blocks and hazards."""
    for z in scn.zones:
        col = ZONE_COLOURS.get(z.kind, "#333333")
        ax.add_patch(_box(z.rect, fill=True, alpha=0.25, color=col))
        ax.add_patch(_box(z.rect, fill=False, lw=1.4, ec=col))
        ax.text(z.rect.x0 + 0.3, z.rect.y1 - 0.3, z.id, fontsize=7, va="top", color="black")
    for o in scn.obstacles:
        ax.add_patch(_box(o.rect, color="#222222"))
    for o in scn.truth.hidden_obstacles:
        ax.add_patch(_box(o.rect, fill=False, lw=1.6, ec="red", ls="--"))
    for f in scn.faults:
        if f.rect is not None:
            ax.add_patch(_box(f.rect, fill=False, lw=1.0, ec="magenta", ls=":"))


def _sites_stations_robots(ax: Any, scn: Scenario) -> None:
    """The task sites (grounded at start, or only a prior), the stations and the robots' starts."""
    placed = [(t.site, t.grounded_at_start) for t in scn.tasks
              if t.kind == "executable" and t.site is not None]
    sites = [p for p, grounded in placed if grounded]
    usites = [p for p, grounded in placed if not grounded]
    if sites:
        ax.scatter([p[0] for p in sites], [p[1] for p in sites], s=10, c="#2ca02c", marker="o", zorder=3)
    if usites:
        ax.scatter([p[0] for p in usites], [p[1] for p in usites], s=14, c="orange", marker="x", zorder=3)
    ax.scatter([s.pos[0] for s in scn.stations], [s.pos[1] for s in scn.stations], s=40, c="white",
               edgecolors="black", marker="s", zorder=4)
    ax.scatter([r.start[0] for r in scn.robots], [r.start[1] for r in scn.robots], s=45, c="#1f3cff",
               marker="^", zorder=5)
    for robot in scn.robots:
        ax.annotate(robot.id, robot.start, fontsize=6, xytext=(2, 3), textcoords="offset points")


def _legend(ax: Any) -> None:
    """The legend under the map."""
    handles: list[Any] = [
        mpatches.Patch(color="#222222", label="known obstacle"),
        mpatches.Patch(fill=False, ec="red", ls="--", label="hidden obstacle (truth)"),
        mpatches.Patch(fill=False, ec="magenta", ls=":", label="scheduled path block / hazard"),
        mpatches.Patch(color=UNSURVEYED, label="unsurveyed (prior is wrong)"),
        Line2D([], [], ls="", marker="^", color="#1f3cff", label="robot start"),
        Line2D([], [], ls="", marker="s", mfc="white", mec="black", label="station"),
        Line2D([], [], ls="", marker="o", color="#2ca02c", label="grounded task site"),
        Line2D([], [], ls="", marker="x", color="orange", label="ungrounded task site (prior)"),
    ]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=4, fontsize=8,
              frameon=False)
