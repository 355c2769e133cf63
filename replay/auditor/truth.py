"""Scenario truth in the independent auditor's terms (replay.auditor.auditor): the final truth forest, true robots, true
terrain and true blocking at any tick, regenerated from the declared scenario name and seed (docs/design.md rule 8). It
shares no code with the governor's belief model; it reads `sim2d` only."""

from __future__ import annotations

import math
from collections.abc import Iterable

import msgspec
import numpy as np
import numpy.typing as npt

from governor.events import Forked, MissionDeclared, robot_count_of, stress_of
from replay.auditor.declaration import check_declaration
from replay.errors import AuditError
from sim2d import Scenario, Task, final_forest, generate
from sim2d.errors import Sim2dError
from sim2d.faults import revised
from sim2d.scenario import rect_mask, true_blocked


class Truth:
    """Scenario truth in the auditor's terms: the final forest, true robots, true terrain and true blocking."""

    def __init__(self, scn: Scenario) -> None:
        self.scn = scn
        self.forest: dict[str, Task] = final_forest(scn)
        self.executable = sorted(t.id for t in self.forest.values() if t.kind == "executable")
        self.children: dict[str, list[str]] = {}
        for t in self.forest.values():
            if t.parent is not None:
                self.children.setdefault(t.parent, []).append(t.id)
        self.robots = {r.id: r for r in scn.robots}
        self.height, self.width = scn.grid_shape
        self.cell_m = scn.cell_m
        self.mu_e = scn.truth.terrain.mu_e.copy()
        self._static = true_blocked(scn)
        self._masks: dict[tuple[str, ...], npt.NDArray[np.bool_]] = {}
        self._required: dict[str, frozenset[str]] = {}

    def blocked_at(self, tick: int) -> npt.NDArray[np.bool_]:
        """True blocking at `tick`: static obstacles, path blocks from their tick on, hazards during their life."""
        active = tuple(
            f.id for f in self.scn.faults
            if f.rect is not None and f.kind in ("path_block", "hazard") and f.tick <= tick
            and (f.kind == "path_block" or f.lifetime is None or tick < f.tick + f.lifetime)
        )
        mask = self._masks.get(active)
        if mask is None:
            rects = [f.rect for f in self.scn.faults if f.id in active and f.rect is not None]
            mask = self._static | rect_mask(rects, self.scn.grid_shape, self.cell_m)
            self._masks[active] = mask
        return mask

    def changes_between(self, first: int, last: int) -> list[int]:
        """`first` and every tick in (first, last] at which true blocking changes (a fault starts or a hazard ends)."""
        out = {first}
        for f in self.scn.faults:
            if f.rect is None or f.kind not in ("path_block", "hazard"):
                continue
            for t in (f.tick, None if f.lifetime is None or f.kind != "hazard" else f.tick + f.lifetime):
                if t is not None and first < t <= last:
                    out.add(t)
        return sorted(out)

    def cell_blocked(self, cell: int, tick: int) -> bool:
        """Off the map, or blocked in truth at `tick`."""
        if not 0 <= cell < self.width * self.height:
            return True
        return bool(self.blocked_at(tick)[cell // self.width, cell % self.width])

    def path_blocked(self, path: Iterable[int], tick: int) -> list[int]:
        """The claimed cells that are off the map or blocked in truth at `tick`."""
        mask = self.blocked_at(tick)
        bad = []
        for c in path:
            if not 0 <= c < self.width * self.height or mask[c // self.width, c % self.width]:
                bad.append(c)
        return bad

    def trip_energy(self, robot: str, path: tuple[int, ...]) -> float:
        """Appendix E_trav with β = 0 on the true μ_E; the first cell is where the robot starts and is not charged."""
        r = self.robots[robot]
        total = 0.0
        for a, b in zip(path, path[1:], strict=False):
            ax, ay = a % self.width, a // self.width
            bx, by = b % self.width, b // self.width
            if not (0 <= bx < self.width and 0 <= by < self.height):
                continue
            total += float(self.mu_e[by, bx]) * self.cell_m * math.hypot(bx - ax, by - ay)
        return r.eta_e * total

    def exec_energy(self, robot: str, node: str) -> float:
        return self.robots[robot].eta_e * self.forest[node].energy

    def descendants(self, node: str) -> list[str]:
        out, stack = [], list(self.children.get(node, ()))
        while stack:
            n = stack.pop()
            out.append(n)
            stack.extend(self.children.get(n, ()))
        return out

    def required(self, node: str) -> frozenset[str]:
        """Executable nodes that must be completed before `node` starts: the true preds of it and its ancestors,
        a composite pred standing for every executable node of its subtree."""
        hit = self._required.get(node)
        if hit is not None:
            return hit
        need: set[str] = set()
        cur: str | None = node
        while cur is not None and cur in self.forest:
            t = self.forest[cur]
            for p in t.preds:
                pt = self.forest.get(p)
                if pt is None or pt.kind == "executable":
                    need.add(p)
                else:
                    need.update(d for d in self.descendants(p) if self.forest[d].kind == "executable")
            cur = t.parent
        result = frozenset(need)
        self._required[node] = result
        return result


def scenario_for(decl: MissionDeclared) -> Scenario:
    """Regenerate the declared scenario (at the declared stress, 0 when the declaration carries none, and the
    declared robot count of a sized scenario) and check
    that the whole declaration is that scenario's."""
    stress = stress_of(decl)
    try:
        scn = generate(decl.scenario, decl.seed, stress, robot_count_of(decl))
    except Sim2dError as err:
        raise AuditError(f"cannot regenerate scenario {decl.scenario!r} seed {decl.seed}: {err}") from None
    check_declaration(decl, scn)
    return scn


def forked_scenario(scn: Scenario, forks: Iterable[Forked]) -> Scenario:
    """The scenario a forked ledger ran in: `scn` with each fork's site faults removed and added, in order."""
    for f in forks:
        added = [msgspec.structs.asdict(a) for a in f.added]
        scn = msgspec.structs.replace(scn, faults=revised(scn.faults, f.removed, added))
    return scn
