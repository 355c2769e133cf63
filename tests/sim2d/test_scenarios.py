"""Scenario generators: deterministic from (name, seed), and Table 2 holds for every seed 42-71."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from sim2d import NAMES, counts, decode, encode, final_forest, generate
from sim2d.errors import BadParameter, UnknownScenario
from sim2d.scenario import Scenario, true_blocked

SEEDS = range(42, 72)
TABLE2 = {  # robots, executable nodes, unknown share target, tolerance on the share
    "small": (6, 76, 0.25, 0.01),
    "medium": (12, 207, 0.45, 0.01),
    "large": (20, 328, 0.60, 0.01),
    "xl": (24, 704, 0.70, 0.01),
}


@functools.cache
def scenario(name: str, seed: int) -> Scenario:
    return generate(name, seed)


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_gives_identical_bytes_and_other_seeds_differ(name: str) -> None:
    a = encode(generate(name, 42))
    assert a == encode(generate(name, 42))
    assert a != encode(generate(name, 43))
    assert encode(decode(a)) == a


@pytest.mark.parametrize("name", ["small", "medium", "large", "xl"])
def test_construction_counts_match_table_2_for_every_seed(name: str) -> None:
    robots, nodes, share, tol = TABLE2[name]
    for seed in SEEDS:
        c = counts(scenario(name, seed))
        assert c.robots == robots
        assert abs(c.executable_nodes - nodes) <= 3, (seed, c.executable_nodes)
        assert abs(c.unknown_fraction - share) <= tol, (seed, c.unknown_fraction)
        assert (c.faults == 0) == (name == "small")


def test_factory_counts_match_table_2_for_every_seed() -> None:
    for seed in SEEDS:
        c = counts(scenario("factory", seed))
        assert (c.robots, c.executable_nodes, c.trees, c.cross_tree_dependencies) == (12, 72, 5, 16)
        assert 0.28 <= c.unknown_fraction <= 0.42, (seed, c.unknown_fraction)


def test_factory_inspection_failure_reveals_rework_before_release() -> None:
    scn = scenario("factory", 42)
    reveals = [g for g in scn.truth.groundings if g.outcome == "fail"]
    assert len(reveals) == 2
    final = final_forest(scn)
    initial = {t.id for t in scn.tasks}
    for g in reveals:
        assert g.trigger_node is not None and g.trigger_node.endswith(".measure")
        assert all(c.id not in initial for c in g.children)
        (release, reinspect), = g.add_preds
        assert reinspect in final[release].preds


def test_stress_raises_faults_and_contention() -> None:
    calm, hard = counts(generate("factory", 42, 0.0)), counts(generate("factory", 42, 1.0))
    assert hard.faults > calm.faults
    assert hard.resources < calm.resources
    assert hard.executable_nodes == calm.executable_nodes == 72


@pytest.mark.parametrize("name", NAMES)
def test_forest_is_well_formed(name: str) -> None:
    scn = scenario(name, 42)
    final = final_forest(scn)
    robots = {r.id: r for r in scn.robots}
    for t in final.values():
        assert t.parent is None or final[t.parent].kind == "composite"
        assert all(p in final for p in t.preds)
        if t.kind == "executable":
            assert t.candidates, t.id
            covered = set().union(*(robots[r].capabilities for r in t.candidates))
            assert set(t.capabilities) <= covered
            assert t.site is not None
    # the final precedence graph is acyclic (Kahn)
    indeg = {t: sum(1 for p in final[t].preds) for t in final}
    ready = [t for t, d in indeg.items() if d == 0]
    succ: dict[str, list[str]] = {t: [] for t in final}
    for t in final.values():
        for p in t.preds:
            succ[p].append(t.id)
    seen = 0
    while ready:
        n = ready.pop()
        seen += 1
        for s in succ[n]:
            indeg[s] -= 1
            if indeg[s] == 0:
                ready.append(s)
    assert seen == len(final)


@pytest.mark.parametrize("name", NAMES)
def test_prior_is_wrong_only_where_unsurveyed_and_sites_are_free(name: str) -> None:
    scn = scenario(name, 42)
    surveyed = scn.surveyed > 0.5
    truth, prior = scn.truth.terrain.mu_e, scn.prior.mu_e
    assert np.array_equal(truth[surveyed], prior[surveyed])
    assert not np.allclose(truth[~surveyed], prior[~surveyed])
    blocked = true_blocked(scn)
    for r in scn.robots:
        assert not blocked[int(r.start[1] // scn.cell_m), int(r.start[0] // scn.cell_m)]


def test_bad_names_and_seeds_are_rejected_with_the_valid_names() -> None:
    with pytest.raises(UnknownScenario, match="factory, small, medium, large, xl"):
        generate("huge", 1)
    with pytest.raises(BadParameter):
        generate("small", -1)
    with pytest.raises(BadParameter):
        generate("factory", 1, stress=1.5)


@pytest.mark.parametrize("name", ["small", "medium", "factory"])
def test_the_survey_declares_where_hidden_obstacles_may_lie_not_where_they_are(name: str) -> None:
    from sim2d.scenario import rect_mask
    from sim2d.terrain import make_prior, survey_suspects

    scn = generate(name, 42)
    shape = scn.grid_shape
    surveyed = scn.surveyed > 0.5
    hidden = [rect_mask([o.rect], shape, scn.cell_m) for o in scn.truth.hidden_obstacles]
    suspect = survey_suspects(scn.seed, shape, hidden)
    anywhere = np.logical_or.reduce(hidden)
    assert not (anywhere & surveyed).any() and not (suspect & surveyed).any()
    assert (suspect & ~anywhere).sum() > anywhere.sum()  # the declaration does not trace the obstacles' shapes
    plain = make_prior(scn.truth.terrain, surveyed)
    raised = scn.prior.sigma_e - plain.sigma_e
    assert (raised[anywhere] > 0).all() and (raised[~suspect] >= 0).all()
    assert np.array_equal(scn.prior.mu_e, plain.mu_e)
