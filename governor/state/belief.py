"""The one terrain update rule: how a measured cell moves the world belief B^world (sans-I/O, pure).

A robot's `terrain` observation carries, for each cell it lists, a measurement (m_E, m_T) of the true per-cell
costs μ_E (J/m) and μ_T (s/m), taken with the terrain sensor the mission declares: Gaussian noise of standard
deviation s_E, s_T (`WorldSpec.sensor_sigma_e`, `WorldSpec.sensor_sigma_t`). Each field of a cell's belief (μ, σ)
— the prior until the cell is first measured, then the last update — is fused with the measurement by the scalar
Kalman (Gaussian product) update

    μ' = (μ/σ² + m/s²) / (1/σ² + 1/s²),    σ'² = 1 / (1/σ² + 1/s²),

so the mean moves toward the measurement by the share of the two precisions and σ only shrinks; n measurements
of one cell leave σ ≤ s/√n (up to the rounding below). A belief with σ = 0 is certain and stays as it is. A fused
(μ', σ') is kept to six significant digits (`fuse_cell`: a correctly rounded decimal, the same on every machine):
far finer than any sensor noise, and it keeps the measured cells — which come to cover most of the map — short
in snapshots. The governor's fold and a robot folding the same ledger call the same `fuse_cell` on the same
floats, so they hold bit-identical beliefs and price a path alike.

`terrain_problem` is what the intake refuses a terrain observation for (a recorded rejection, never a fold
error): a mission whose world declares no sensor noise, values that are not two per cell, a cell off the map, a
measurement that is not a finite non-negative number.

`WorldBelief` is the State's part holding B^world: the declared prior, the measured cells, the cells believed
blocked (by whom and when) and those a robot has seen free.

`Cells` is the measured-cells dict a fold writes: a plain dict (it encodes, compares and decodes as one) that
also hands over which cells the fold changed: `written`, the cells this fold wrote, and `parent`, the dict it
was copied from, held weakly (it pins nothing). A reader that derived something from an earlier dict of the
lineage (the verifier's cost rows, governor.derive.beliefs) rewrites only the cells written since
(`written_between`) instead of comparing every measured cell. Invariant: for every cell c not in `written`,
`cells.get(c) is parent.get(c)` — a parent is a frozen state's dict, not written again."""

from __future__ import annotations

import math
import struct
import weakref
from typing import Any, TypeVar

import msgspec
import numpy as np

from governor.model import CellBelief, WorldSpec

T = TypeVar("T")

_F64 = struct.Struct("<d")


class WorldBelief(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """B^world: the prior, measured cells, cells believed blocked (cell -> why) and cells seen free (cell ->
    robot@tick), written only through a fold draft."""

    world: WorldSpec | None = None
    cells: dict[int, CellBelief] = {}
    blocked: dict[int, str] = {}
    sensed: dict[int, str] = {}


LINEAGE_DEPTH = 8


class Cells(dict[int, CellBelief]):
    """Measured cells with the cells written since the dict they were copied from (see the module docstring)."""

    __slots__ = ("parent", "written", "__weakref__")

    parent: weakref.ref[Cells] | None
    written: set[int]

    @classmethod
    def written_from(cls, src: dict[int, CellBelief]) -> Cells:
        """A copy of `src` to write; it names `src` as its parent (weakly) when `src` is a Cells."""
        out = cls(src)
        out.parent = weakref.ref(src) if isinstance(src, Cells) else None
        out.written = set()
        return out

    def __reduce__(self) -> tuple[type[dict[int, CellBelief]], tuple[dict[int, CellBelief]]]:
        """Pickled as the plain dict it is (the parent is a weak reference, a record of this process only)."""
        return (dict, (dict(self),))


def _lineage(cells: dict[int, CellBelief]) -> list[tuple[dict[int, CellBelief], set[int]]]:
    """`cells` and its live ancestors (up to LINEAGE_DEPTH), each with the cells written since it was the dict
    reached: [(cells, ∅), (parent, written), (grandparent, written ∪ parent's written), ...]."""
    out: list[tuple[dict[int, CellBelief], set[int]]] = [(cells, set())]
    cur: dict[int, CellBelief] | None = cells
    acc: set[int] = set()
    while isinstance(cur, Cells) and cur.parent is not None and len(out) <= LINEAGE_DEPTH:
        acc = acc | cur.written
        cur = cur.parent()
        if cur is None:
            break
        out.append((cur, acc))
    return out


def written_between(old: dict[int, CellBelief], new: dict[int, CellBelief]) -> set[int] | None:
    """A superset of the cells where `new` may differ from `old`, from the fold's record: the cells written on the
    way from their nearest common live ancestor to each (None if they have none within LINEAGE_DEPTH folds: then
    only a comparison of every cell tells)."""
    if old is new:
        return set()
    up = _lineage(new)
    for anc, acc in up:  # the common case: old is an ancestor of new
        if anc is old:
            return acc
    mine = {id(anc): (anc, acc) for anc, acc in _lineage(old)}
    for anc, acc in up:
        hit = mine.get(id(anc))
        if hit is not None and hit[0] is anc:
            return acc | hit[1]
    return None


def fuse(mu: T, sigma: T, m: T, s: float) -> tuple[T, T]:
    """(μ', σ') of a Gaussian belief (μ, σ) after a measurement m with noise s > 0 (floats or numpy arrays;
    where σ = 0 use `fuse_cell`, which keeps a certain belief)."""
    a = 1.0 / (sigma * sigma)  # type: ignore[operator]
    b = 1.0 / (s * s)
    total = a + b
    mu2 = (mu * a + m * b) / total  # type: ignore[operator]
    var = 1.0 / total
    sd = math.sqrt(var) if isinstance(var, float) else np.sqrt(var)  # both correctly rounded (IEEE)
    return mu2, sd  # type: ignore[return-value]


def noise_of(world: WorldSpec | None) -> tuple[float, float] | None:
    """The declared terrain sensor noise (s_E, s_T), or None when the mission declares none (or one that is not a
    finite positive number: then no terrain report can be folded, and each is refused)."""
    if world is None:
        return None
    se, st = world.sensor_sigma_e, world.sensor_sigma_t
    if se is msgspec.UNSET or st is msgspec.UNSET:
        return None
    se, st = float(se), float(st)  # type: ignore[arg-type]
    return (se, st) if all(math.isfinite(x) and x > 0 for x in (se, st)) else None


def prior_cell(world: WorldSpec, cell: int) -> CellBelief:
    """The declared prior of one cell, read from the grids' bytes (the caller checked the cell is on the map)."""
    off = 8 * cell
    read = _F64.unpack_from
    return CellBelief(mu_e=read(world.mu_e.data, off)[0], sigma_e=read(world.sigma_e.data, off)[0],
                      mu_t=read(world.mu_t.data, off)[0], sigma_t=read(world.sigma_t.data, off)[0])


def fuse_cell(b: CellBelief, m_e: float, m_t: float, noise: tuple[float, float]) -> CellBelief:
    """A cell's belief after one measurement (m_E, m_T), to six significant digits; a field with σ = 0 is kept."""
    me, se = (b.mu_e, b.sigma_e) if b.sigma_e == 0.0 else _digits(*fuse(b.mu_e, b.sigma_e, m_e, noise[0]))
    mt, st = (b.mu_t, b.sigma_t) if b.sigma_t == 0.0 else _digits(*fuse(b.mu_t, b.sigma_t, m_t, noise[1]))
    return CellBelief(mu_e=me, sigma_e=se, mu_t=mt, sigma_t=st)


def _digits(mu: float, sigma: float) -> tuple[float, float]:
    return float(f"{mu:.6g}"), float(f"{sigma:.6g}")


def observe_terrain(world: WorldSpec, cells: dict[int, CellBelief], ob: Any) -> None:
    """Fold one (already checked) terrain observation into `cells`, the observed-cell beliefs being written (a
    `Cells` records the cells written)."""
    noise = noise_of(world)
    assert noise is not None, "terrain observations are checked at intake"
    v = ob.values
    if isinstance(cells, Cells):
        cells.written.update(ob.cells)
    for i, c in enumerate(ob.cells):
        b = cells.get(c)
        cells[c] = fuse_cell(b if b is not None else prior_cell(world, c), v[2 * i], v[2 * i + 1], noise)


def changed_cells(old: dict[int, CellBelief], new: dict[int, CellBelief]) -> list[tuple[int, CellBelief]] | None:
    """The cells of `new` whose belief is not the very record `old` holds (records are frozen and replaced when
    they change, so identity means unchanged); None if `new` lacks one of `old`'s cells."""
    out: list[tuple[int, CellBelief]] = []
    shared = 0
    get = old.get
    for c, b in new.items():
        o = get(c)
        if o is not None:
            shared += 1
            if o is b:
                continue
        out.append((c, b))
    return out if shared == len(old) else None


def terrain_problem(world: WorldSpec | None, ob: Any) -> str | None:
    """Why a terrain observation cannot be folded (None if it can)."""
    if noise_of(world) is None or world is None:
        return "malformed: the mission declares no terrain sensor"
    if len(ob.values) != 2 * len(ob.cells):
        return "malformed: terrain observation needs two values (measured μ_E, μ_T) per cell"
    n = world.mu_e.width * world.mu_e.height
    if _plainly_fine(ob.cells, ob.values, n):
        return None
    if any(type(c) is not int or not 0 <= c < n for c in ob.cells):
        return "malformed: terrain observation names a cell off the map"
    if not all(type(x) in (int, float) and math.isfinite(x) and x >= 0 for x in ob.values):
        return "malformed: terrain measurement is not a finite non-negative number"
    return None


_INT = frozenset({int})
_NUMBER = frozenset({int, float})


def _plainly_fine(cells: Any, values: Any, n: int) -> bool:
    """True if every cell is an int on the map and every value a finite non-negative int or float, tested with
    whole-sequence builtins; False whenever that cannot be told so (then the per-item tests give the reason)."""
    try:
        return bool(cells) and (
            _INT.issuperset(map(type, cells)) and min(cells) >= 0 and max(cells) < n
            and _NUMBER.issuperset(map(type, values)) and all(map(math.isfinite, values)) and min(values) >= 0
        )
    except (TypeError, ValueError, OverflowError):
        return False
