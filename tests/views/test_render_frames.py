"""The animation tells the truth of each moment: a frame shows the commitments made by its tick with the outcomes
known then (no future bar already "completed"), is titled with the ledger version of that moment (not the
final one), and the GIF says how far it is; 24 robots get 24 distinct colours; breakdowns are marked."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from forestboard.view import palette, render
from replay.views import MissionView, Pose


def test_a_frame_shows_only_what_was_known_at_its_tick(factory_view: MissionView) -> None:
    v = factory_view
    at_start = render.known_commitments(v, 0)
    assert all(outcome == "in progress" for _, outcome in at_start)  # nothing has finished at tick 0
    middle = v.end_tick // 3
    mid = render.known_commitments(v, middle)
    assert 0 < len(mid) < len(v.commitments)
    assert all(cm.tick <= middle for cm, _ in mid)
    assert any(outcome == "in progress" and cm.outcome == "completed" for cm, outcome in mid)  # not yet known
    at_end = render.known_commitments(v, v.end_tick)
    assert [(cm, o) for cm, o in at_end] == [(cm, cm.outcome) for cm in v.commitments]  # the PNG: everything


def test_each_frame_is_titled_with_its_own_version_and_progress_is_told(
        factory_view: MissionView, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    titled: list[tuple[int, int]] = []
    real = render._title

    def spy(view: MissionView, fig: Any, tick: int, version: int) -> None:
        titled.append((tick, version))
        real(view, fig, tick, version)

    monkeypatch.setattr(render, "_title", spy)
    told: list[tuple[int, int]] = []
    n = render.gif(factory_view, str(tmp_path / "m.gif"), frames=6, progress=lambda d, t: told.append((d, t)))
    versions = [v for _, v in titled]
    assert versions[0] == 1  # tick 0: the declaration alone
    assert versions == sorted(versions) and len(set(versions)) > 2
    assert versions[-1] == factory_view.version
    assert told == [(k, n) for k in range(1, n + 1)]


def _lab(hex_colour: str) -> np.ndarray:
    def lin(c: float) -> float:
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4

    r, g, b = (lin(c) for c in palette.rgb(hex_colour))
    xyz = ((0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047, 0.2126 * r + 0.7152 * g + 0.0722 * b,
           (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883)
    fx, fy, fz = (t ** (1 / 3) if t > 0.008856 else 7.787 * t + 16 / 116 for t in xyz)
    return np.array([116 * fy - 16, 500 * (fx - fy), 200 * (fy - fz)])


def test_24_robots_get_24_distinct_colours() -> None:
    robots = tuple(f"r{i:02d}" for i in range(1, 25))
    colours = [palette.robot_colour(robots, r) for r in robots]
    assert len(set(colours)) == 24
    worst = min(float(np.linalg.norm(_lab(a) - _lab(b))) for a, b in itertools.combinations(colours, 2))
    assert worst >= 20, worst  # CIE76: 20 and more reads as another colour at a glance (the old palette: 4.6)
    assert all(np.linalg.norm(_lab(c) - _lab(render.FLOOR)) >= 25 for c in colours)  # visible on the floor


def test_a_breakdown_and_the_return_are_marked(factory_view: MissionView) -> None:
    v = MissionView(**{**factory_view.__dict__, "poses": {"r01": [
        Pose(10, 1.0, 1.0, 90.0, "working", None), Pose(20, 1.0, 1.0, 90.0, "broken", None),
        Pose(30, 1.0, 1.0, 90.0, "broken", None), Pose(40, 1.0, 1.0, 90.0, "idle", None)]}})
    assert render.robot_events(v, v.end_tick) == [(20, "r01", True), (40, "r01", False)]
    assert render.robot_events(v, 25) == [(20, "r01", True)]
