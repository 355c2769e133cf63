"""The warehouse scenario: sized by its robot count, orders grounded when they arrive, every site reachable, the
robot count declared so an auditor regenerates the same truth, and a count refused where it does not apply."""

from __future__ import annotations

import functools

import msgspec
import numpy as np
import pytest
from scipy import ndimage

from governor.events import robot_count_of
from peers.convert import declare
from replay.auditor.declaration import check_declaration
from replay.errors import AuditError
from sim2d import ROBOTS_RANGE, counts, encode, final_forest, generate
from sim2d.errors import BadParameter
from sim2d.scenario import Scenario, cell_of, true_blocked


@functools.cache
def warehouse(n: int, seed: int = 42) -> Scenario:
    return generate("warehouse", seed, robots=n)


@pytest.mark.parametrize("n", [10, 37, 200])
def test_the_fleet_has_the_asked_robot_count_and_the_forest_grows_with_it(n: int) -> None:
    scn = warehouse(n)
    assert len(scn.robots) == n == len({r.id for r in scn.robots})
    assert counts(scn).executable_nodes > 40 * n
    kinds = {r.kind for r in scn.robots}
    assert kinds == {"amr", "lifter", "tugger"}


def test_two_hundred_robots_have_at_least_ten_thousand_task_nodes_over_the_mission() -> None:
    assert counts(warehouse(200)).executable_nodes >= 10_000


def test_the_robot_count_is_part_of_what_is_generated() -> None:
    assert encode(warehouse(10)) == encode(generate("warehouse", 42, robots=10))
    assert encode(warehouse(10)) != encode(generate("warehouse", 42, robots=11))
    assert encode(warehouse(10)) != encode(warehouse(10, seed=43))
    assert len(generate("warehouse", 42).robots) == 100  # the default


def test_a_robot_count_out_of_range_or_for_a_fixed_fleet_is_refused() -> None:
    lo, hi = ROBOTS_RANGE
    for bad in (lo - 1, hi + 1, 0, -5):
        with pytest.raises(BadParameter, match="robots"):
            generate("warehouse", 42, robots=bad)
    with pytest.raises(BadParameter, match="fixed fleet"):
        generate("factory", 42, robots=12)
    assert len(generate("warehouse", 42, robots=lo).robots) == lo  # the ends of the range are accepted
    assert len(generate("factory", 42).robots) == 12


def test_every_pick_is_grounded_when_its_order_arrives() -> None:
    scn = warehouse(25)
    by_id = {t.id: t for t in scn.tasks}
    picks = [t for t in scn.tasks if ".p" in t.id and t.kind == "executable"]
    assert picks and all(not t.grounded_at_start for t in picks)
    reveal = {g.node: g for g in scn.truth.groundings}
    arrivals = set()
    for t in picks:
        g = reveal[t.id]
        tote = by_id[g.trigger_node or ""]
        assert (g.trigger, g.outcome, tote.id) == ("outcome", "done", t.id.split(".")[0] + ".tote")
        assert tote.earliest is not None and tote.id in t.preds
        arrivals.add(tote.earliest)
        assert g.attrs is not None and g.attrs.preds == t.preds  # the truth keeps the order's precedence
    assert len(arrivals) > len(picks) // 10  # orders arrive over the mission, not all at the start
    assert {c for t in picks for c in reveal[t.id].attrs.capabilities} >= {"carry", "lift"}  # type: ignore[union-attr]


@pytest.mark.parametrize("n", [10, 100])
def test_every_site_and_start_is_free_and_reachable_from_every_robot(n: int) -> None:
    scn = warehouse(n)
    free = ~true_blocked(scn)
    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
    shape = scn.grid_shape
    homes = {int(labels[cy, cx]) for cx, cy in (cell_of(r.start, shape, scn.cell_m) for r in scn.robots)}
    assert len(homes) == 1 and 0 not in homes
    for t in final_forest(scn).values():
        if t.kind == "executable":
            assert t.site is not None
            cx, cy = cell_of(t.site, shape, scn.cell_m)
            assert labels[cy, cx] in homes, t.id


def test_capabilities_lift_and_tow_each_have_candidates_of_the_orders_column() -> None:
    scn = warehouse(50)
    robots = {r.id: r for r in scn.robots}
    for t in final_forest(scn).values():
        if t.kind == "executable":
            assert t.candidates and all(set(t.capabilities) <= set(robots[r].capabilities) for r in t.candidates)
            assert len(t.candidates) < len(scn.robots)  # a team, not the whole fleet
    caps = {c for t in scn.tasks for c in t.capabilities}
    assert {"lift", "tow"} <= caps


def test_the_declaration_carries_the_robot_count_and_the_auditor_regenerates_with_it() -> None:
    scn = warehouse(10)
    decl = declare(scn, "ours")
    assert robot_count_of(decl) == 10
    check_declaration(decl, generate(decl.scenario, decl.seed, 0.0, robot_count_of(decl)))
    for forged in (msgspec.structs.replace(decl, robot_count=11), msgspec.structs.replace(decl, robot_count=msgspec.UNSET)):
        with pytest.raises(AuditError, match="robots"):
            check_declaration(forged, generate(forged.scenario, forged.seed, 0.0, robot_count_of(forged)))
    fixed = declare(generate("factory", 42), "ours")
    assert fixed.robot_count is msgspec.UNSET and b"robot_count" not in msgspec.json.encode(fixed)
