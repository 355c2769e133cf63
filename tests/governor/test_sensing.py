"""Terrain that learns: robots report measured cells, the fold fuses them into the beliefs by the Kalman rule of
governor.state.belief, and every planner (robots', governor-side sources') and Ω price on the same updated beliefs."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from forestboard.app.session import run_mission
from governor.derive.beliefs import belief, cost_field
from governor.derive.cache import Derived
from governor.cycle.intake import refusal
from governor.errors import NotApplicable
from governor.events import EpochStarted, FeedbackRecorded, MissionDeclared, TerrainMeasured
from governor.fold.evolve import evolve, fold, initial_state
from governor.messages import Report
from governor.fold.ledger_fold import decode_envelope
from governor.model import CellBelief, RobotStatus
from governor.state.belief import fuse, fuse_cell, prior_cell, terrain_problem
from ledger import open_ledger
from peers.convert import declare
from peers.sources.planning import BeliefPlanner, BlockedOnlyPlanner
from peers.robot.robot import RobotPeer
from peers.robot.terrain_belief import TerrainBelief
from sim2d import generate
from sim2d.terrain import make_prior


def test_the_update_is_the_gaussian_product() -> None:
    mu, sigma, m, s = 100.0, 20.0, 130.0, 10.0
    mu2, sd2 = fuse(mu, sigma, m, s)
    assert mu2 == pytest.approx((mu / sigma**2 + m / s**2) / (1 / sigma**2 + 1 / s**2), rel=1e-12)
    assert sd2 == pytest.approx(math.sqrt(1 / (1 / sigma**2 + 1 / s**2)), rel=1e-12)
    assert mu < mu2 < m and sd2 < min(sigma, s)
    # n equal measurements leave σ ≤ s/√n, and the float and array forms agree bit for bit
    b = CellBelief(mu_e=mu, sigma_e=sigma, mu_t=1.0, sigma_t=0.5)
    for _ in range(4):
        b = fuse_cell(b, m, 1.2, (s, 0.1))
    assert b.sigma_e <= s / 2 + 1e-12 and abs(b.mu_e - m) < abs(mu - m)
    arr_mu, arr_sd = fuse(np.array([mu]), np.array([sigma]), np.array([m]), s)
    assert (float(arr_mu[0]), float(arr_sd[0])) == (mu2, sd2)
    # a certain belief stays as it is
    certain = CellBelief(mu_e=5.0, sigma_e=0.0, mu_t=1.0, sigma_t=0.0)
    assert fuse_cell(certain, 50.0, 9.0, (s, 0.1)) == certain


def _declared(name: str = "small", seed: int = 42) -> tuple[MissionDeclared, object]:
    scn = generate(name, seed)
    return declare(scn, "ours"), scn


def test_the_fold_starts_from_the_prior_and_refuses_what_it_cannot_fold() -> None:
    decl, _ = _declared()
    assert decl.world is not None and decl.world.sensor_sigma_e is not msgspec.UNSET
    s0 = fold(initial_state(), [decl, EpochStarted(epoch=1, tick=0)])
    rid = decl.robots[0].id
    ob = TerrainMeasured(cells=(7, 8), values=(200.0, 1.0, 10.0, 0.5))
    s1 = evolve(s0, FeedbackRecorded(epoch=1, robot=rid, tick=0, x=1.0, y=1.0, energy=1.0, status=RobotStatus.IDLE,
                                     observations=(ob,)))
    noise = (float(decl.world.sensor_sigma_e), float(decl.world.sensor_sigma_t))  # type: ignore[arg-type]
    assert s1.belief.cells[7] == fuse_cell(prior_cell(decl.world, 7), 200.0, 1.0, noise)
    assert s1.belief.cells[8] == fuse_cell(prior_cell(decl.world, 8), 10.0, 0.5, noise)
    assert belief(s1, 7).sigma_e < belief(s0, 7).sigma_e
    assert cost_field(s1, 1.0)[7, 0] == s1.belief.cells[7].mu_e + s1.belief.cells[7].sigma_e
    for bad, why in (((1.0, 2.0, 3.0), "two values"), ((-1.0, 2.0, 3.0, 4.0), "non-negative"),
                     ((math.inf, 2.0, 3.0, 4.0), "non-negative")):
        o = TerrainMeasured(cells=(7, 8), values=bad)
        assert why in (terrain_problem(s0.belief.world, o) or "")
        fb = FeedbackRecorded(epoch=1, robot=rid, tick=0, x=1.0, y=1.0, energy=1.0, status=RobotStatus.IDLE, observations=(o,))
        assert why in (refusal(s0, 1, rid, Report(epoch=1, feedback=fb, bids=())) or "")
        with pytest.raises(NotApplicable):
            evolve(s0, fb)
    off = TerrainMeasured(cells=(10**7,), values=(1.0, 1.0))
    assert "off the map" in (terrain_problem(s0.belief.world, off) or "")
    silent = msgspec.structs.replace(decl.world, sensor_sigma_e=msgspec.UNSET)
    assert "no terrain sensor" in (terrain_problem(silent, ob) or "")


def test_a_robots_feedback_carries_terrain_and_the_belief_moves_toward_the_truth() -> None:
    # a survey that knows nothing: the prior is the field mean with inflated σ everywhere
    base = generate("small", 42)
    scn = msgspec.structs.replace(base, prior=make_prior(base.truth.terrain, np.zeros(base.grid_shape, dtype=bool)))
    decl = declare(scn, "ours")
    rid = decl.robots[0].id
    peer = RobotPeer(rid, decl, scn)  # type: ignore[arg-type]
    peer.on_event(decl, 0)
    s0 = fold(initial_state(), [decl, EpochStarted(epoch=1, tick=0)])
    fb = peer.answer(1, 20, ()).feedback
    terrain = [ob for ob in fb.observations if isinstance(ob, TerrainMeasured)]
    assert len(terrain) == 1 and len(terrain[0].cells) > 5
    cells = terrain[0].cells
    assert refusal(s0, 1, rid, Report(epoch=1, feedback=fb, bids=())) is None
    s1 = evolve(s0, fb)
    # it bids on its report before seeing it recorded, in the arithmetic the fold uses
    _, planning = peer.terrain.planning()
    assert [float(planning[1].ravel()[c]) for c in cells] == [s1.belief.cells[c].sigma_e for c in cells]
    truth = scn.truth.terrain.mu_e.ravel()
    before = np.array([belief(s0, c).mu_e for c in cells])
    after = np.array([belief(s1, c).mu_e for c in cells])
    assert np.abs(after - truth[list(cells)]).mean() < np.abs(before - truth[list(cells)]).mean()
    assert all(belief(s1, c).sigma_e < belief(s0, c).sigma_e for c in cells)
    # reported once: the next answer does not list these cells again, and the robot bids on what was recorded
    peer.on_event(fb, 2)
    again = [ob for ob in peer.answer(2, 40, ()).feedback.observations if isinstance(ob, TerrainMeasured)]
    assert not again or set(again[0].cells).isdisjoint(cells)
    mu_e = peer.terrain.fields[0].ravel()
    assert [float(mu_e[c]) for c in cells] == [s1.belief.cells[c].mu_e for c in cells]


def test_the_planners_price_on_the_measured_cells() -> None:
    decl, _ = _declared()
    s0 = fold(initial_state(), [decl, EpochStarted(epoch=1, tick=0)])
    s1 = msgspec.structs.replace(s0, belief=msgspec.structs.replace(s0.belief, cells={5: CellBelief(mu_e=999.0, sigma_e=1.0, mu_t=9.0, sigma_t=1.0)}))
    for planner in (BeliefPlanner(known_only=True), BlockedOnlyPlanner()):
        prior_cost = float(planner.grid(s0).cost_e.ravel()[5])
        grid = planner.grid(s1)
        assert float(grid.cost_e.ravel()[5]) == pytest.approx(999.0 + decl.params.beta * 1.0)
        assert float(grid.cost_e.ravel()[5]) != prior_cost
        assert float(planner.grid(s0).cost_e.ravel()[5]) == prior_cost  # a changed dict is seen


def test_small_42_is_deterministic_and_robots_hold_the_governors_beliefs(tmp_path: Path) -> None:
    a = run_mission("small", 42, "ours", peers="inproc", ledger=tmp_path / "a.mcap")
    b = run_mission("small", 42, "ours", peers="inproc", ledger=tmp_path / "b.mcap")
    assert a.head_hash == b.head_hash and a.state_digest == b.state_digest
    store, _ = open_ledger(a.ledger)
    try:
        events = [decode_envelope(env) for env in store.read(0, store.head().count)]
    finally:
        store.close()
    decl = events[0]
    assert isinstance(decl, MissionDeclared)
    state = fold(initial_state(), events)
    assert len(state.belief.cells) > 100  # the fleet measured a good part of the map
    robot_view = TerrainBelief(decl.robots[0].id, decl, generate("small", 42))
    for ev in events:
        if isinstance(ev, FeedbackRecorded):
            robot_view.on_feedback(ev)
    flat = [f.ravel() for f in robot_view.fields]
    for c, cb in state.belief.cells.items():
        assert (float(flat[0][c]), float(flat[1][c]), float(flat[2][c]), float(flat[3][c])) == (
            cb.mu_e, cb.sigma_e, cb.mu_t, cb.sigma_t)


def test_the_cost_field_laid_over_the_last_one_equals_a_fresh_one() -> None:
    decl, _ = _declared()
    rid = decl.robots[0].id
    s = fold(initial_state(), [decl, EpochStarted(epoch=1, tick=0)])
    cache = Derived()
    states = [s]
    for k, cells in enumerate(((3, 4, 5), (5, 6), (100, 3))):
        ob = TerrainMeasured(cells=cells, values=tuple(float(10 + k + j) for j in range(2 * len(cells))))
        s = evolve(s, FeedbackRecorded(epoch=1, robot=rid, tick=0, x=1.0, y=1.0, energy=1.0, status=RobotStatus.IDLE,
                                       observations=(ob,)))
        states.append(s)
        assert np.array_equal(cost_field(s, 1.0, cache), cost_field(s, 1.0))
    # an earlier state (fewer measured cells) after a later one: rebuilt, not laid over
    assert np.array_equal(cost_field(states[1], 1.0, cache), cost_field(states[1], 1.0))


@pytest.mark.parametrize(("cells", "values", "why"), [
    ((7, 8), (1.0, 2, 3.0, 0.0), None),
    ((7, True), (1.0, 2.0, 3.0, 4.0), "off the map"),  # a bool is not a cell
    ((7, -1), (1.0, 2.0, 3.0, 4.0), "off the map"),
    ((7, 8), (1.0, False, 3.0, 4.0), "non-negative"),
    ((7, 8), (1.0, math.nan, 3.0, 4.0), "non-negative"),
    ((7, 8), (-1.0, 10**400, 3.0, 4.0), "non-negative"),  # refused before the huge int is looked at
    ((7, 8), (1.0, "2", 3.0, 4.0), "non-negative"),
    ((), (), None),
])
def test_terrain_problems_item_by_item(cells: tuple[object, ...], values: tuple[object, ...], why: str | None) -> None:
    decl, _ = _declared()
    ob = msgspec.structs.replace(TerrainMeasured(cells=(0,), values=(0.0, 0.0)), cells=cells, values=values)
    problem = terrain_problem(decl.world, ob)
    assert (problem is None) if why is None else (why in (problem or ""))
