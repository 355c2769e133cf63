"""A robot's terrain: what it reports it measured, and the belief it plans its bids on (sans-I/O).

Reporting rule (bounded ledger growth). Whenever the robot senses (the free cells within its sensor radius,
`World.free_cells_near`, at the ticks it senses clear ground), the cells it has never reported and of which the
ledger holds no reading yet (from any robot) join its pending set; its next feedback carries those still
unread, ascending, as ONE `terrain` observation of measured (μ_E, μ_T) pairs (`sim2d.terrain.measure`: the true
costs with the declared sensor noise, a pure function of seed, robot and cell). One reading already brings a
cell's σ below the sensor's own s, so a second adds little: a cell is read once in a mission, or by a few robots
when they sense it in the same epoch, and the terrain reports are bounded by the free cells, not by robots ×
cells. A robot standing still adds nothing; blocked cells are not measured (nothing drives there).

Belief rule. The robot starts from the declared prior and folds every `terrain` observation the ledger records
(its own included, once recorded, and in ledger order) with governor.state.belief's update — the governor's fold, in
the same arithmetic — so its bid planner prices paths on the beliefs Ω checks them against. The governor records
an epoch's feedback before it verifies that epoch's bids, so the robot bids on the ledger's belief with its own
report of the epoch folded in (`planning`): the cells it just measured are the ones around where it stands, where
its paths start. What other robots measured in the same epoch it cannot know yet; a claim made stale by that is
refused by Ω as optimistic, and the next epoch's bid prices it. `planning` returns a key that changes with the
belief, for the planner's grid cache."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from governor.events import FeedbackRecorded, MissionDeclared, TerrainMeasured
from governor.model import CellBelief
from governor.state.belief import fuse_cell, noise_of
from sim2d import Scenario
from sim2d.terrain import measure

FloatGrid = npt.NDArray[np.float64]


class TerrainBelief:
    """One robot's terrain reports and terrain belief."""

    def __init__(self, robot_id: str, decl: MissionDeclared, scn: Scenario) -> None:
        self.id, self.seed = robot_id, decl.seed
        self.noise = noise_of(decl.world)
        self._truth = (scn.truth.terrain.mu_e.copy(), scn.truth.terrain.mu_t.copy())
        self.fields: tuple[FloatGrid, FloatGrid, FloatGrid, FloatGrid] = tuple(  # type: ignore[assignment]
            np.array(g, dtype=np.float64) for g in (scn.prior.mu_e, scn.prior.sigma_e, scn.prior.mu_t,
                                                              scn.prior.sigma_t))
        self.version = 0
        self.reported: set[int] = set()  # cells this robot reported or the ledger holds a reading of
        self.pending: set[int] = set()
        self._own: tuple[npt.NDArray[np.int64], FloatGrid] | None = None  # reported, not yet seen recorded
        self._taken = 0
        self._planning: tuple[tuple[int, int], tuple[FloatGrid, FloatGrid, FloatGrid, FloatGrid]] | None = None

    def sense(self, cells: Iterable[int]) -> None:
        """Cells sensed now: those never reported are reported with the next feedback."""
        if self.noise is not None:
            self.pending.update(c for c in cells if c not in self.reported)

    def take(self) -> TerrainMeasured | None:
        """The pending cells' measurements as one terrain observation (None if there are none)."""
        self.pending -= self.reported  # read by another robot since it was sensed
        if not self.pending or self.noise is None:
            return None
        cells = sorted(self.pending)
        self.reported |= self.pending
        self.pending = set()
        m_e, m_t = measure(*self._truth, np.asarray(cells, dtype=np.int64), self.noise, self.seed, self.id)
        values = tuple(v for pair in zip(m_e, m_t, strict=True) for v in pair)
        self._own = (np.asarray(cells, dtype=np.int64), np.asarray(values, dtype=np.float64))
        self._taken += 1
        return TerrainMeasured(cells=tuple(cells), values=values)

    def planning(self) -> tuple[tuple[int, int], tuple[FloatGrid, FloatGrid, FloatGrid, FloatGrid]]:
        """(key, (μ_E, σ_E, μ_T, σ_T)) to bid on: the ledger's belief with this robot's unrecorded report in."""
        if self._own is None:
            return (self.version, 0), self.fields
        key = (self.version, self._taken)
        if self._planning is None or self._planning[0] != key:
            fields = tuple(f.copy() for f in self.fields)
            self._fold(*self._own, fields)  # type: ignore[arg-type]
            self._planning = (key, fields)  # type: ignore[assignment]
        return self._planning  # type: ignore[return-value]

    def on_feedback(self, fb: FeedbackRecorded) -> None:
        """Fold the terrain observations of one recorded feedback (the governor recorded it: it is well formed)."""
        if self.noise is None:
            return
        if fb.robot == self.id:
            self._own = None
        for ob in fb.observations:
            if isinstance(ob, TerrainMeasured) and ob.cells:
                self.reported.update(ob.cells)  # read: nobody reports it again (nor a peer restarted from the ledger)
                self._fold(np.asarray(ob.cells, dtype=np.int64), np.asarray(ob.values, dtype=np.float64), self.fields)
                self.version += 1

    def _fold(self, cells: npt.NDArray[np.int64], values: FloatGrid,
              fields: tuple[FloatGrid, FloatGrid, FloatGrid, FloatGrid]) -> None:
        """The governor's fold, cell by cell in observation order, with its `fuse_cell` on the same floats."""
        assert self.noise is not None
        mu_e, sigma_e, mu_t, sigma_t = (f.reshape(-1) for f in fields)  # views: writes land in `fields`
        for k, c in enumerate(cells.tolist()):
            b = fuse_cell(CellBelief(mu_e=float(mu_e[c]), sigma_e=float(sigma_e[c]), mu_t=float(mu_t[c]),
                                     sigma_t=float(sigma_t[c])), float(values[2 * k]), float(values[2 * k + 1]),
                          self.noise)
            mu_e[c], sigma_e[c], mu_t[c], sigma_t[c] = b.mu_e, b.sigma_e, b.mu_t, b.sigma_t
