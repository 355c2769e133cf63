"""Assumption 1 for passability: a commitment may only cross ground whose passability is known — surveyed at the
start, or sensed free by a robot since. Unknown ground is refused by Ω_res, and a `clear` observation makes it
known."""

from __future__ import annotations

import msgspec
import numpy as np

import sim2d
from governor.events import ClearSeen, FeedbackRecorded
from governor.fold.evolve import evolve
from peers.convert import declare
from sim2d.scenario import rect_mask
from test_verify import assign, failing, line, mission


def _surveyed_only(cells: tuple[int, ...]):
    s = mission()
    assert s.belief.world is not None
    return msgspec.structs.replace(s, belief=msgspec.structs.replace(s.belief, world=msgspec.structs.replace(s.belief.world, surveyed=cells)))


def test_a_path_over_unknown_ground_is_refused_and_sensing_it_makes_it_known() -> None:
    s = _surveyed_only(tuple(range(0, 2)))  # only cells 0 and 1 of row 0 were surveyed
    p = assign(s, "a", {"r1": line(0, 3)})
    assert "cell 2 has not been surveyed or sensed" in failing(s, p)["res"]
    seen = evolve(s, FeedbackRecorded(epoch=0, robot="r1", tick=0, x=0.5, y=0.5, energy=100.0,
                                      observations=(ClearSeen(cells=(2, 3)),)))
    assert seen.belief.sensed == {2: "r1@0", 3: "r1@0"}
    assert failing(seen, msgspec.structs.replace(p, version=seen.version)) == {}


def test_a_world_without_a_survey_record_knows_every_cell() -> None:
    s = mission()
    assert s.belief.world is not None and s.belief.world.surveyed is None
    assert failing(s, assign(s, "a", {"r1": line(0, 3)})) == {}


def test_declared_missions_carry_the_survey_and_hidden_obstacles_lie_outside_it() -> None:
    for name in ("factory", "medium", "large"):
        scn = sim2d.generate(name, 42)
        decl = declare(scn, "ours")
        assert decl.world is not None and decl.world.surveyed is not None
        surveyed = np.zeros(scn.grid_shape[0] * scn.grid_shape[1], dtype=bool)
        surveyed[list(decl.world.surveyed)] = True
        hidden = rect_mask([o.rect for o in scn.truth.hidden_obstacles], scn.grid_shape, scn.cell_m).ravel()
        assert hidden.any() and not (hidden & surveyed).any(), name


def test_declared_missions_carry_every_scheduled_hazard_as_a_closed_window_and_nothing_else() -> None:
    for name, seed in (("factory", 44), ("large", 42)):
        scn = sim2d.generate(name, seed)
        hazards = [f for f in scn.faults if f.kind == "hazard"]
        assert hazards, (name, seed)
        decl = declare(scn, "ours")
        windows = {c.id: c for c in decl.constraints}
        assert set(windows) == {f"notice-{f.id}" for f in hazards}
        for f in hazards:
            c = windows[f"notice-{f.id}"]
            assert f.rect is not None and f.lifetime is not None
            truth = np.flatnonzero(rect_mask([f.rect], scn.grid_shape, scn.cell_m).ravel())
            assert c.scope.cells == tuple(int(x) for x in truth)
            assert (c.type, c.guard, c.since, c.until, c.source) == ("keepout", "window", f.tick,
                                                                       f.tick + f.lifetime, "site-ops")
            assert c.status.value == "candidate"  # hard only once the governor opens it at its tick
