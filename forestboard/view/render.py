"""Pictures of a mission from its view (matplotlib, Agg backend): the map with every robot's driven trajectory,
the task sites coloured by node state, the obstacles known at start, the cells learnt blocked and the keepouts,
beside a Gantt chart of the commitments (one row per robot, bars coloured by outcome, lock intervals under
them, repair commitments hatched and repair openings marked). `png` draws the view at its last tick; `gif`
animates the mission frame by frame with the pillow writer."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import PillowWriter  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from governor.model import cell_at  # noqa: E402
from governor.model import is_diagnostic  # noqa: E402
from governor.state.counts import MissionCounts  # noqa: E402
from forestboard.view import palette  # noqa: E402
from replay.views import OUTCOMES, Commitment, MissionView  # noqa: E402

FLOOR = "#f6f5f0"


def png(view: MissionView, out: str, dpi: int = 110) -> Callable[[float, float], tuple[int, int]]:
    """Draw the view at its last tick to `out`; returns where a map point (x, y metres) lies in the picture
    (column, row in pixels), for a reader that checks what was drawn where."""
    fig, (ax_map, ax_gantt) = _figure(view)
    _draw_map(view, ax_map, view.end_tick)
    _draw_gantt(view, ax_gantt, view.end_tick)
    _title(view, fig, view.end_tick, view.version)
    fig.savefig(out, dpi=dpi)
    scale, height = dpi / fig.dpi, fig.get_size_inches()[1] * dpi
    to_data = ax_map.transData.frozen()
    plt.close(fig)

    def pixel(x: float, y: float) -> tuple[int, int]:
        px, py = to_data.transform((x, y))
        return int(round(px * scale)), int(round(height - py * scale))

    return pixel


def gif(view: MissionView, out: str, frames: int = 40, fps: int = 8, dpi: int = 70,
        progress: Callable[[int, int], None] | None = None) -> int:
    """Animate the mission to `out` (GIF, pillow writer); returns the frames drawn. Each frame shows what was
    known at its tick — commitments made by then, outcomes known by then, the ledger version then — and
    `progress(done, total)` is told after each frame."""
    fig, (ax_map, ax_gantt) = _figure(view)
    ticks = sorted({int(round(t)) for t in np.linspace(0, view.end_tick, max(2, frames))})

    writer = PillowWriter(fps=fps)
    with writer.saving(fig, out, dpi):
        for k, tick in enumerate(ticks, 1):  # one draw per frame: the map and the Gantt as known at `tick`
            ax_map.clear()
            ax_gantt.clear()
            _draw_map(view, ax_map, tick)
            _draw_gantt(view, ax_gantt, tick)
            _title(view, fig, tick, view.version_at(tick))
            writer.grab_frame()
            if progress is not None:
                progress(k, len(ticks))
    plt.close(fig)
    return len(ticks)


def _figure(view: MissionView) -> tuple[Any, tuple[Any, Any]]:
    m = view.map
    aspect = (m.height / m.width) if m.width else 1.0
    fig = plt.figure(figsize=(15, max(6.0, 7.5 * min(aspect, 1.4))))
    grid = fig.add_gridspec(1, 2, width_ratios=(1.0, 1.35), left=0.04, right=0.985, top=0.9, bottom=0.16,
                            wspace=0.12)
    return fig, (fig.add_subplot(grid[0]), fig.add_subplot(grid[1]))


def _minutes(view: MissionView, tick: int) -> float:
    return view.seconds(tick) / 60.0


def _title(view: MissionView, fig: Any, tick: int, version: int) -> None:
    epoch = max((e for e, t in view.epochs if t <= tick), default=0)
    text = (f"{view.mission}  ·  {view.scenario}, seed {view.seed}, method {view.method}  ·  "
            f"t = {_minutes(view, tick):.1f} min (tick {tick}, epoch {epoch})  ·  ledger version {version}")
    if fig.texts:
        fig.texts[0].set_text(text)
    else:
        fig.suptitle(text, fontsize=12, x=0.5, y=0.97)


def _map_image(view: MissionView, tick: int) -> np.ndarray:
    m = view.map
    img = np.empty((m.height, m.width, 3))
    img[:, :] = palette.rgb(FLOOR)
    for cells, hue in ((m.static_blocked, palette.OBSTACLE), (view.blocked_at(tick), palette.LEARNT_BLOCKED)):
        if cells:
            idx = np.fromiter(cells, dtype=np.int64)
            img.reshape(-1, 3)[idx[idx < m.width * m.height]] = palette.rgb(hue)
    return img


def _draw_map(view: MissionView, ax: Any, tick: int) -> None:
    m = view.map
    w, h = m.width * m.cell_m, m.height * m.cell_m
    ax.imshow(_map_image(view, tick), origin="lower", extent=(0, w, 0, h), interpolation="nearest", zorder=0)
    for span in view.constraints:
        if span.live(tick) and span.cells:
            hue = palette.WINDOW if span.guard == "window" else palette.KEEPOUT
            xs, ys = zip(*map(m.center, span.cells))
            ax.scatter(xs, ys, marker="s", s=(72 * m.cell_m / max(w, h) * 6.0) ** 2, color=hue, alpha=0.35,
                       linewidths=0, zorder=1)
    _draw_sites(view, ax, tick)
    for r in view.robots:
        pts = driven(view, r, tick)
        if not pts:
            continue
        xs, ys = zip(*pts)
        colour = palette.robot_colour(view.robots, r)
        ax.plot(xs, ys, color=colour, lw=1.6, alpha=0.85, zorder=3, solid_capstyle="round")
        ax.plot(xs[-1], ys[-1], marker="o", ms=9, mfc=colour, mec="white", mew=1.5, zorder=5)
        ax.annotate(r, (xs[-1], ys[-1]), xytext=(5, 5), textcoords="offset points", fontsize=7, color=colour,
                    weight="bold", zorder=6)
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("map: driven trajectories, task sites by node state", fontsize=10)


def driven(view: MissionView, robot: str, tick: int) -> list[tuple[float, float]]:
    """The route `robot` drove up to `tick`: its reported poses, joined along the committed paths it was
    following between two reports (one path, or the end of one and the start of the next), else straight."""
    m = view.map
    poses = [p for p in view.poses.get(robot, ()) if p.tick <= tick]
    paths = [cm.paths[robot] for cm in view.commitments if robot in cm.paths and len(cm.paths[robot]) > 1]
    out = [(poses[0].x, poses[0].y)] if poses else []
    for a, b in zip(poses, poses[1:]):
        ca, cb = (cell_at(m.width, m.height, m.cell_m, p.x, p.y) for p in (a, b))
        leg = _leg(paths, ca, cb) if ca is not None and cb is not None and ca != cb else None
        out += [m.center(c) for c in leg[1:-1]] if leg else []
        out.append((b.x, b.y))
    return out


def _leg(paths: list[tuple[int, ...]], ca: int, cb: int) -> list[int] | None:
    for k in range(len(paths) - 1, -1, -1):
        p = paths[k]
        if ca in p and cb in p and p.index(ca) <= p.index(cb):
            return list(p[p.index(ca): p.index(cb) + 1])
        nxt = paths[k + 1] if k + 1 < len(paths) else None
        if nxt is not None and ca in p and cb in nxt and p[-1] == nxt[0]:
            return list(p[p.index(ca):]) + list(nxt[1: nxt.index(cb) + 1])
    return None


def counts_at(view: MissionView, tick: int) -> MissionCounts | None:
    """The mission's counts (governor.state.counts) as of `tick`: the last epoch that ended by then."""
    last = None
    for t, c in view.progress:
        if t > tick:
            break
        last = c
    return last


def _draw_sites(view: MissionView, ax: Any, tick: int) -> None:
    """Task sites as diamonds coloured by state, surveys and scouts as small dots; the legend's numbers are the
    mission's counts (governor.state.counts), the same as `info`, `audit` and the progress line."""
    states = view.node_states(tick)
    by_state: dict[str, list[tuple[float, float]]] = {}
    probes: list[tuple[float, float]] = []
    for node, (x, y, known) in view.sites.items():
        if known <= tick:
            (probes if is_diagnostic(node) else by_state.setdefault(states.get(node, "open"), [])).append((x, y))
    counts = counts_at(view, tick)
    handles = []
    for state, hue in palette.STATE_COLOURS.items():
        pts = by_state.get(state)
        n = counts.task_states.get(state, 0) if counts is not None else len(pts or ())
        if pts:
            xs, ys = zip(*pts)
            ax.scatter(xs, ys, s=22, marker="D", color=hue, edgecolors="black", linewidths=0.4, zorder=4)
        if pts or n:
            handles.append(Patch(color=hue, label=f"{state} ({n})"))
    if probes:
        xs, ys = zip(*probes)
        ax.scatter(xs, ys, s=6, marker="o", color="#777777", zorder=3)
        n = counts.surveys_and_scouts if counts is not None else len(probes)
        handles.append(Patch(color="#777777", label=f"surveys and scouts ({n})"))
    handles += [Patch(color=palette.OBSTACLE, label="obstacle"), Patch(color=palette.LEARNT_BLOCKED,
                                                                         label="learnt blocked")]
    if any(s.live(tick) for s in view.constraints):
        handles.append(Patch(color=palette.KEEPOUT, alpha=0.35, label="keepout / window"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize=7,
              frameon=False)


def _draw_gantt(view: MissionView, ax: Any, tick: int) -> None:
    """The commitments made by `tick`, one row per robot, each coloured by its outcome as known at `tick`;
    repairs opened, breakdowns of robots and their return by then; the 'now' line at `tick`."""
    rows = {r: i for i, r in enumerate(view.robots)}
    bars: dict[tuple[int, bool], list[tuple[tuple[float, float], str]]] = {}
    locks: list[list[tuple[float, float]]] = []
    for cm, outcome in known_commitments(view, tick):
        x0, x1 = _minutes(view, cm.start), _minutes(view, max(cm.end, cm.start + 1))
        for y in (rows[r] for r in cm.robots if r in rows):
            bars.setdefault((y, bool(cm.repair)), []).append(((x0, x1 - x0), palette.OUTCOME_COLOURS[outcome]))
            locks += [[(_minutes(view, s), y + 0.39), (_minutes(view, e), y + 0.39)] for _, s, e in cm.locks]
    for (y, repair), spans in bars.items():
        ax.broken_barh([x for x, _ in spans], (y - 0.31, 0.62), facecolors=[c for _, c in spans],
                       edgecolors="black" if repair else "white", linewidths=0.6 if repair else 0.4,
                       hatch="////" if repair else None)
    ax.add_collection(LineCollection(locks, colors="#222222", linewidths=1.4, capstyle="butt"))
    repairs = [line.tick for line in view.logs if line.kind == "repair" and line.tick <= tick]
    _mark_robot_events(view, ax, rows, tick)
    for t in repairs:
        ax.axvline(_minutes(view, t), color=palette.KEEPOUT, ls="--", lw=1.0)
        ax.annotate("repair", (_minutes(view, t), len(rows) - 0.4), fontsize=7, color=palette.KEEPOUT,
                    ha="left", xytext=(2, 0), textcoords="offset points")
    ax.set_yticks(range(len(rows)), list(rows))
    for label in ax.get_yticklabels():
        label.set_color(palette.robot_colour(view.robots, label.get_text()))
    ax.set_ylim(len(rows) - 0.4, -0.6)
    ax.set_xlim(0, max(_minutes(view, view.end_tick), 1e-6) * 1.01)
    ax.set_xlabel("simulated time (min)")
    ax.set_title("commitments per robot (committed interval, coloured by outcome)", fontsize=10)
    ax.grid(axis="x", color="#dddddd", lw=0.6)
    ax.set_axisbelow(True)
    handles = [Patch(color=palette.OUTCOME_COLOURS[o], label=o) for o in OUTCOMES]
    handles += [Patch(facecolor="white", edgecolor="black", hatch="////", label="repair commitment"),
                plt.Line2D([], [], color="#222222", lw=1.4, label="lock held"),
                plt.Line2D([], [], color=palette.KEEPOUT, ls="--", lw=1.0, label="repair opened"),
                plt.Line2D([], [], color="black", marker="X", ls="", label="robot broke down"),
                plt.Line2D([], [], color="black", marker="P", ls="", label="robot back in service")]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=4, fontsize=8,
              frameon=False)
    ax.axvline(_minutes(view, tick), color="black", lw=1.2)


def known_commitments(view: MissionView, tick: int) -> list[tuple[Commitment, str]]:
    """The commitments made by `tick`, each with its outcome as known at `tick` ("in progress" until it ends)."""
    return [(cm, cm.outcome if cm.ended is not None and cm.ended <= tick else "in progress")
            for cm in view.commitments if cm.tick <= tick]


def robot_events(view: MissionView, tick: int) -> list[tuple[int, str, bool]]:
    """(tick, robot, down?) each time, by `tick`, a robot reported itself broken (down) or working again after
    a breakdown (up)."""
    out: list[tuple[int, str, bool]] = []
    for robot, poses in view.poses.items():
        down = False
        for p in poses:
            if p.tick > tick:
                break
            now = p.status == "broken"
            if now != down:
                out.append((p.tick, robot, now))
                down = now
    return sorted(out)


def _mark_robot_events(view: MissionView, ax: Any, rows: dict[str, int], tick: int) -> None:
    for t, robot, down in robot_events(view, tick):
        if robot in rows:
            ax.plot(_minutes(view, t), rows[robot], marker="X" if down else "P", ms=10, color="black",
                    mec="white", mew=0.8, zorder=6, ls="")


def pair_png(a: MissionView, b: MissionView, out: str, *, mark: int | None = None, labels: tuple[str, str] = ("A", "B"),
             dpi: int = 90) -> None:
    """Two missions one above the other (map and Gantt chart each, on one time axis), the fork point `mark` (a
    tick) drawn on both Gantt charts (`forestboard compare --png`)."""
    fig = plt.figure(figsize=(15, 13))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.35), left=0.04, right=0.985, top=0.94, bottom=0.08,
                            wspace=0.12, hspace=0.42)
    end = max(a.end_tick, b.end_tick)
    for row, (view, label) in enumerate(((a, labels[0]), (b, labels[1]))):
        ax_map, ax_gantt = fig.add_subplot(grid[row, 0]), fig.add_subplot(grid[row, 1])
        _draw_map(view, ax_map, view.end_tick)
        _draw_gantt(view, ax_gantt, view.end_tick)
        ax_gantt.set_xlim(0, max(_minutes(view, end), 1e-6) * 1.01)
        ax_map.set_title(f"{label}: {len(view.commitments)} commitments, ends at "
                         f"{_minutes(view, view.end_tick):.1f} min", fontsize=10)
        if mark is not None:
            ax_gantt.axvline(_minutes(view, mark), color="#c0392b", lw=2.0)
            ax_gantt.annotate("fork point", (_minutes(view, mark), -0.5), fontsize=8, color="#c0392b",
                              xytext=(3, 0), textcoords="offset points")
    fig.suptitle(f"{a.scenario}, seed {a.seed}: {labels[0]} above, {labels[1]} below", fontsize=12)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
