"""What every governor-side proposal source shares (the repairer and replanner, the baseline allocators, the noisy
proposer): plans on the governor's BELIEF map, the robots free to take work, and the mission parameters, all read
from the `State` the decision cycle hands a source. Pricing — B(C, v), the predicted interval, tick rounding — is
governor.derive.cost, the rule the robots bid with too; the sources never restate it.

A planner keeps one sim2d CostGrid and rebuilds it only when the belief it was built from changed: the prior
fields are decoded once and the measured cells (`state.belief.cells`, governor.state.belief's updates) written over them
whenever that dict changes (`evolve` replaces a dict when it writes to it, and the one the fields were built from
is held, so identity is a sound version key) — every governor-side source prices on the beliefs Ω checks; the
known-blocked cells are compared by content (the dict the grid was built from is held, so an unchanged dict is
recognised by identity and a replaced one by its cells — a count would miss one cell clearing while another
blocks); the hard keepouts by value, the world by identity and, for a known-ground planner,
the sensed cells by count (`evolve` only ever adds to them). The planner is an explicit object owned by its
source, never module state.

A travel claim is the robot's belief-map path from the cell it stands in to the node's site, with E_trav and
Δt_trav of that path and the execution energy e_v^(r) the robot will claim (docs/design.md rule 11: the claim is what Ω
checks; the planner does not search on the verifier's behalf)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from governor.derive.cost import exec_energy, to_ticks
from governor.events import Params
from governor.model import (
    UNAVAILABLE,
    Attributes,
    CellBelief,
    WorldSpec,
    grid_array,
    site_notice,
    window_open,
)
from governor.proposals import TravelClaim
from governor.state.state import State
from sim2d import NoPath
from sim2d.planner import CostGrid
from sim2d.scenario import cell_of


FloatGrid = npt.NDArray[np.float64]


def params_of(state: State) -> Params:
    """The declared mission parameters."""
    return state.mission.params


def world_of(state: State) -> WorldSpec:
    """The declared world prior (ValueError for a mission without a world: there is no map to plan on)."""
    if state.belief.world is None:
        raise ValueError("the mission declares no world to plan on")
    return state.belief.world


def attrs_of(state: State, nid: str) -> Attributes:
    """The grounded attributes θ_v of node `nid` (ValueError if it has none: only grounded work is offered)."""
    attrs = state.forest.nodes[nid].attrs
    if attrs is None:
        raise ValueError(f"node {nid!r} is not grounded")
    return attrs


def idle_robots(state: State) -> list[str]:
    """Robots that are not lost or broken and have no committed work, by id."""
    return [rid for rid, r in sorted(state.board.robots.items()) if r.status not in UNAVAILABLE and not r.trace]


class BeliefPlanner:
    """Plans on the governor's current belief map (prior fields updated by the measured cells, known-blocked
    cells, hard keepouts). With
    `known_only`, ground whose passability nobody knows (neither surveyed nor sensed) is avoided too — the plans a
    verified method needs, since Ω refuses paths over unknown ground; the baselines' allocators plan without it."""

    def __init__(self, known_only: bool = False) -> None:
        self.known_only = known_only
        self._key: tuple[tuple[int, ...], int, int] | None = None
        self._blocked: dict[int, str] | None = None
        self._grid: CostGrid | None = None
        self._arrays: tuple[FloatGrid, FloatGrid, FloatGrid, FloatGrid] | None = None
        self._cells: dict[int, CellBelief] | None = None  # the measured cells the fields were built from
        self._fields: tuple[FloatGrid, FloatGrid, FloatGrid, FloatGrid] | None = None

    def prior(self, world: WorldSpec) -> tuple[FloatGrid, FloatGrid, FloatGrid, FloatGrid]:
        """μ_E, σ_E, μ_T, σ_T of the declared prior as 2-D arrays (decoded once)."""
        if self._arrays is None:
            mu_e, sigma_e, mu_t, sigma_t = (
                grid_array(g).reshape(g.height, g.width).astype(np.float64)
                for g in (world.mu_e, world.sigma_e, world.mu_t, world.sigma_t)
            )
            self._arrays = (mu_e, sigma_e, mu_t, sigma_t)
        return self._arrays

    def fields(self, state: State) -> tuple[FloatGrid, FloatGrid, FloatGrid, FloatGrid]:
        """μ_E, σ_E, μ_T, σ_T believed now: the prior with the measured cells of `state.belief.cells` written over it."""
        if self._fields is not None and self._cells is state.belief.cells:
            return self._fields
        arrays = self.prior(world_of(state))
        if state.belief.cells:
            cells = np.fromiter(state.belief.cells, dtype=np.int64, count=len(state.belief.cells))
            vals = np.array([(b.mu_e, b.sigma_e, b.mu_t, b.sigma_t) for b in state.belief.cells.values()], dtype=np.float64)
            arrays = tuple(a.copy() for a in arrays)  # type: ignore[assignment]
            for k, a in enumerate(arrays):
                a.flat[cells] = vals[:, k]
        self._fields, self._cells = arrays, state.belief.cells
        return arrays

    def _fresh(self, state: State, key: tuple[tuple[int, ...], int, int]) -> bool:
        """Whether the cached grid was built from `key`, from the measured cells and from the known-blocked cells
        `state` holds now."""
        if self._grid is None or self._key != key or self._blocked is None or self._cells is not state.belief.cells:
            return False
        return self._blocked is state.belief.blocked or self._blocked.keys() == state.belief.blocked.keys()

    def _remember(self, state: State, key: tuple[tuple[int, ...], int, int], grid: CostGrid) -> CostGrid:
        self._grid, self._key, self._blocked = grid, key, state.belief.blocked
        return grid

    def grid(self, state: State) -> CostGrid:
        """The cost grid of the current beliefs (rebuilt when they changed)."""
        world = world_of(state)
        hard = sorted({c for con in state.board.constraints.values() if con.type == "keepout"
                       and con.status.value in ("verified-hard", "protective") for c in con.scope.cells})
        unknown_aware = self.known_only and world.surveyed is not None
        key = (tuple(hard), id(world), len(state.belief.sensed) if unknown_aware else -1)
        if self._grid is not None and self._fresh(state, key):
            return self._grid
        mask = np.zeros((world.mu_e.height, world.mu_e.width), dtype=bool)
        if unknown_aware:
            mask[:] = True
            known = np.fromiter(list(world.surveyed or ()) + list(state.belief.sensed), dtype=np.int64)
            if known.size:
                mask.flat[known] = False
        cells = np.fromiter(list(state.belief.blocked) + hard, dtype=np.int64)
        if cells.size:
            mask.flat[cells] = True
        beta = params_of(state).beta
        return self._remember(state, key, CostGrid(*self.fields(state), mask, world.mu_e.cell_m, beta))

    def claim(self, state: State, rid: str, attrs: Attributes) -> TravelClaim | None:
        """Robot `rid`'s travel claim from where it stands to the site of `attrs`, or None if it has no path."""
        world = world_of(state)
        w, h, cm = world.mu_e.width, world.mu_e.height, world.mu_e.cell_m
        robot = state.board.robots[rid]

        def cell(px: float, py: float) -> tuple[int, int]:
            return cell_of((px, py), (h, w), cm)

        try:
            plan = self.grid(state).plan(cell(robot.x, robot.y), cell(attrs.x, attrs.y), robot.eta_e, robot.eta_t)
        except NoPath:
            return None
        ticks = to_ticks(plan.time_s, params_of(state).tick_s)
        return TravelClaim(robot=rid, path=tuple(c[1] * w + c[0] for c in plan.cells), energy=plan.energy,
                           ticks=ticks, exec_energy=exec_energy(robot.eta_e, attrs.energy))


class BlockedOnlyPlanner(BeliefPlanner):
    """The baselines' map: the believed fields, known-blocked cells and the declared site windows open at the
    planned start (the current tick) — the mission specification every method receives — but none of the
    temporary constraints the governed blackboard admits (sensed hazards, protective holds)."""

    def grid(self, state: State) -> CostGrid:
        """The cost grid of the believed fields, the known-blocked cells and the open declared windows (rebuilt
        when they changed)."""
        world = world_of(state)
        size = world.mu_e.width * world.mu_e.height
        windows = sorted({c for con in state.board.constraints.values() if site_notice(con)
                          and window_open(con, state.clock.tick, state.clock.tick) for c in con.scope.cells if 0 <= c < size})
        key: tuple[tuple[int, ...], int, int] = (tuple(windows), id(world), -1)
        if self._grid is not None and self._fresh(state, key):
            return self._grid
        mask = np.zeros((world.mu_e.height, world.mu_e.width), dtype=bool)
        cells = np.fromiter(list(state.belief.blocked) + windows, dtype=np.int64)
        if cells.size:
            mask.flat[cells] = True
        beta = params_of(state).beta
        return self._remember(state, key, CostGrid(*self.fields(state), mask, world.mu_e.cell_m, beta))
