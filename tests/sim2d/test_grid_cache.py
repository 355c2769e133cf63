"""Robots that hold the same belief share one cost grid, and a shared grid plans exactly what a private one does."""

from __future__ import annotations

import threading

import numpy as np

from sim2d import generate
from sim2d.planner import CostGrid, GridCache


def _fields() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    scn = generate("medium", 42)
    p = scn.prior
    return p.mu_e, p.sigma_e, p.mu_t, p.sigma_t, scn.cell_m


def test_the_same_belief_gets_the_same_grid_and_another_belief_its_own() -> None:
    mu_e, sigma_e, mu_t, sigma_t, cm = _fields()
    cache = GridCache(size=2)
    mask = np.zeros(mu_e.shape, dtype=bool)
    first = cache.grid(mu_e, sigma_e, mu_t, sigma_t, mask, cm, 1.0)
    assert cache.grid(mu_e.copy(), sigma_e, mu_t, sigma_t, mask.copy(), cm, 1.0) is first
    mask[3, 4] = True
    assert cache.grid(mu_e, sigma_e, mu_t, sigma_t, mask, cm, 1.0) is not first
    assert cache.grid(mu_e, sigma_e, mu_t, sigma_t, np.zeros_like(mask), cm, 0.5) is not first


def test_a_shared_grid_searched_from_many_threads_plans_what_a_private_grid_plans() -> None:
    mu_e, sigma_e, mu_t, sigma_t, cm = _fields()
    mask = np.zeros(mu_e.shape, dtype=bool)
    mask[10:20, 15] = True
    shared = GridCache().grid(mu_e, sigma_e, mu_t, sigma_t, mask, cm, 1.0)
    h, w = mask.shape
    pairs = [((x % w, (3 * x) % h), ((7 * x) % w, (5 * x + 1) % h)) for x in range(60)]
    pairs = [(s, g) for s, g in pairs if not mask[s[1], s[0]] and not mask[g[1], g[0]]]
    got: dict[int, list[object]] = {}

    def plan_all(k: int) -> None:
        got[k] = [shared.plan(s, g, 1.5, 0.5) for s, g in pairs]

    threads = [threading.Thread(target=plan_all, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    private = CostGrid(mu_e, sigma_e, mu_t, sigma_t, mask, cm, 1.0)
    expected = [private.plan(s, g, 1.5, 0.5) for s, g in pairs]
    assert all(got[k] == expected for k in range(4))
