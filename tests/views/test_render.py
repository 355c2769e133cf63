"""Rendered pictures checked for what they show: robot-coloured trajectory pixels where the robots drove, the
Gantt chart's outcome colours, an animation whose frames change."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

from forestboard.view import palette, render
from replay.views import MissionView


def _near(img: Image.Image, xy: tuple[int, int], hex_colour: str, radius: int = 3, tol: int = 40) -> bool:
    want = [int(c * 255) for c in palette.rgb(hex_colour)]
    x0, y0 = xy
    for x in range(x0 - radius, x0 + radius + 1):
        for y in range(y0 - radius, y0 + radius + 1):
            if 0 <= x < img.width and 0 <= y < img.height:
                px = img.getpixel((x, y))[:3]
                if all(abs(a - b) <= tol for a, b in zip(px, want)):
                    return True
    return False


def _count(img: Image.Image, hex_colour: str, tol: int = 12) -> int:
    want = np.array([int(c * 255) for c in palette.rgb(hex_colour)])
    pixels = np.asarray(img.convert("RGB"), dtype=int)
    return int((np.abs(pixels - want) <= tol).all(axis=2).sum())


def test_the_png_shows_each_robots_route_and_the_commitments(factory_view: MissionView, tmp_path: Path) -> None:
    out = tmp_path / "mission.png"
    pixel = render.png(factory_view, str(out))
    with Image.open(out) as raw:
        img = raw.convert("RGB")
    assert img.width >= 1200 and img.height >= 500
    ends = {r: render.driven(factory_view, r, factory_view.end_tick)[-1] for r in factory_view.robots}
    for robot in factory_view.robots:
        route = render.driven(factory_view, robot, factory_view.end_tick)
        last = route[-1]
        # its marker, or the marker of a robot that stopped on top of it
        here = [palette.robot_colour(factory_view.robots, r) for r, (x, y) in ends.items()
                if abs(x - last[0]) < 2 and abs(y - last[1]) < 2]
        assert any(_near(img, pixel(*last), c, radius=6) for c in here), f"{robot}: no marker at {last}"
        if len(route) > 2:  # a point halfway along the route it drove: drawn in some robot's colour
            mid = route[len(route) // 2]
            assert any(_near(img, pixel(*mid), c, radius=4) for c in palette.ROBOT_COLOURS[:len(factory_view.robots)])
    # an obstacle cell of the static map is drawn in the obstacle colour
    cell = factory_view.map.static_blocked[len(factory_view.map.static_blocked) // 2]
    assert _near(img, pixel(*factory_view.map.center(cell)), palette.OBSTACLE, radius=1, tol=10)
    assert _count(img, palette.OUTCOME_COLOURS["completed"]) > 2000  # the Gantt bars of completed commitments


def test_an_empty_corner_has_no_trajectory(factory_view: MissionView, tmp_path: Path) -> None:
    """The check above can fail: a map point no robot came near has no robot colour."""
    out = tmp_path / "mission.png"
    pixel = render.png(factory_view, str(out))
    with Image.open(out) as raw:
        img = raw.convert("RGB")
    visited = {(round(x), round(y)) for r in factory_view.robots
               for x, y in render.driven(factory_view, r, factory_view.end_tick)}
    m = factory_view.map
    far = next((x + 0.5, y + 0.5) for y in range(int(m.height * m.cell_m) - 1, 0, -1)
               for x in range(int(m.width * m.cell_m) - 1, 0, -1)
               if all(abs(x - vx) > 4 or abs(y - vy) > 4 for vx, vy in visited))
    assert not any(_near(img, pixel(*far), c, radius=2, tol=20) for c in palette.ROBOT_COLOURS[:12])


def test_the_gif_animates_the_mission(factory_view: MissionView, tmp_path: Path) -> None:
    out = tmp_path / "mission.gif"
    frames = render.gif(factory_view, str(out), frames=6)
    with Image.open(out) as img:
        seen = [frame.convert("RGB").copy() for frame in ImageSequence.Iterator(img)]
    assert frames == 6 and len(seen) == 6
    assert seen[0].size[0] >= 600
    assert seen[0].tobytes() != seen[-1].tobytes()


@pytest.mark.parametrize("tick_share", [0.25])
def test_a_picture_at_an_earlier_tick_shows_less_route(factory_view: MissionView, tick_share: float) -> None:
    tick = int(factory_view.end_tick * tick_share)
    robot = factory_view.robots[0]
    assert len(render.driven(factory_view, robot, tick)) <= len(render.driven(factory_view, robot,
                                                                             factory_view.end_tick))
