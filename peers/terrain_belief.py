"""A robot's terrain: what it reports it measured, and the belief it plans its bids on (sans-I/O).

Reporting rule (bounded ledger growth). Whenever the robot senses (the free cells within its sensor radius,
`World.free_cells_near`, at the ticks it senses clear ground), the cells it has never reported join its pending
set; its next feedback carries them, ascending, as ONE `terrain` observation of measured (μ_E, μ_T) pairs
(`sim2d.terrain.measure`: the true costs with the declared sensor noise, a pure function of seed, robot and
cell). A robot reports each cell at most once in a mission, so a mission's terrain reports are bounded by
robots × free cells, and a robot standing still adds nothing. Blocked cells are not measured (nothing drives
there).

Belief rule. The robot starts from the declared prior and folds every `terrain` observation the ledger records
(its own included, once recorded, and in ledger order) with governor.sensing's update — the governor's fold, in
the same arithmetic — so its bid planner prices paths on the beliefs Ω checks them against. Its own report of
the current epoch is priced only after the governor has recorded it (the bids of an epoch are made on the
belief of the ledger so far). `version` counts the folds, a cache key for the planner's grid."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from governor.events import FeedbackRecorded, MissionDeclared, Observation
from governor.sensing import fuse, noise_of
from sim2d import Scenario
from sim2d.terrain import measure

FloatGrid = npt.NDArray[np.float64]


class TerrainBelief:
    """One robot's terrain reports and terrain belief."""

    def __init__(self, robot_id: str, decl: MissionDeclared, scn: Scenario) -> None:
        self.id, self.seed = robot_id, decl.seed
        self.noise = noise_of(decl.world)
        self._truth = (scn.truth.terrain.mu_e.array(), scn.truth.terrain.mu_t.array())
        self.fields: tuple[FloatGrid, FloatGrid, FloatGrid, FloatGrid] = tuple(  # type: ignore[assignment]
            np.array(g.array(), dtype=np.float64) for g in (scn.prior.mu_e, scn.prior.sigma_e, scn.prior.mu_t,
                                                              scn.prior.sigma_t))
        self.version = 0
        self.reported: set[int] = set()
        self.pending: set[int] = set()

    def sense(self, cells: Iterable[int]) -> None:
        """Cells sensed now: those never reported are reported with the next feedback."""
        if self.noise is not None:
            self.pending.update(c for c in cells if c not in self.reported)

    def take(self) -> Observation | None:
        """The pending cells' measurements as one terrain observation (None if there are none)."""
        if not self.pending or self.noise is None:
            return None
        cells = sorted(self.pending)
        self.reported |= self.pending
        self.pending = set()
        m_e, m_t = measure(*self._truth, np.asarray(cells, dtype=np.int64), self.noise, self.seed, self.id)
        values = tuple(v for pair in zip(m_e, m_t, strict=True) for v in pair)
        return Observation(kind="terrain", cells=tuple(cells), values=values)

    def on_feedback(self, fb: FeedbackRecorded) -> None:
        """Fold the terrain observations of one recorded feedback (the governor recorded it: it is well formed)."""
        if self.noise is None:
            return
        for ob in fb.observations:
            if ob.kind == "terrain" and ob.cells:
                if fb.robot == self.id:  # a peer restarted from the ledger does not report its cells again
                    self.reported.update(ob.cells)
                self._fold(np.asarray(ob.cells, dtype=np.int64), np.asarray(ob.values, dtype=np.float64))

    def _fold(self, cells: npt.NDArray[np.int64], values: FloatGrid) -> None:
        assert self.noise is not None
        if np.unique(cells).size != cells.size:  # a cell listed twice is updated twice, as the governor's fold does
            for k in range(cells.size):
                self._fold(cells[k:k + 1], values[2 * k:2 * k + 2])
            return
        mu_e, sigma_e, mu_t, sigma_t = self.fields
        for mu, sigma, m, s in ((mu_e, sigma_e, values[0::2], self.noise[0]),
                                (mu_t, sigma_t, values[1::2], self.noise[1])):
            sd = sigma.flat[cells]
            keep = sd != 0.0  # a certain belief stays as it is
            with np.errstate(divide="ignore", invalid="ignore"):
                mu2, sd2 = fuse(mu.flat[cells], sd, m, s)
            mu.flat[cells[keep]] = mu2[keep]
            sigma.flat[cells[keep]] = sd2[keep]
        self.version += 1
