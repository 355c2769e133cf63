"""Fleets: many robots in one process (`forestboard peer --robots`, `run --fleet-size K`), and how they are named
and written on the command line.

A robot set is a comma list of ids and ranges: `r01-r08`, `r01-r04,r07,r09-r12`. A range is `<prefix><n>-
<prefix><m>` with the same prefix and n <= m; its ids keep the first one's zero padding (`r01-r12` is r01, r02,
..., r12; `r001-r100` is r001 ... r100). A token that is no such range is one id (ids may hold `-`).

`run --peers processes` groups the mission's robots, in id order, into fleets of K (the last may be smaller),
named `fleet1`, `fleet2`, ... By default K is the robots divided by the machine's cores, rounded up: one fleet
process per core (`default_fleet_size`). K = 1 is one process per robot, each with its own robot bundle, as
before fleets."""

from __future__ import annotations

import os
import re

from forestboard.errors import UserError
from governor.keyspace import valid_id

_NUMBERED = re.compile(r"^(.*?)(\d+)$")


def robot_set(text: str, flag: str = "--robots") -> list[str]:
    """The ids a robot set names, in the order written, each once (UserError in one line if it names none or
    a token is no id)."""
    out: list[str] = []
    for token in (t.strip() for t in text.split(",")):
        if not token:
            continue
        for rid in _expand(token, flag):
            if not valid_id(rid):
                raise UserError(f"{flag}: {rid!r} is not a robot id (1-64 letters, digits, '_' or '-')")
            if rid not in out:
                out.append(rid)
    if not out:
        raise UserError(f"{flag}: names no robot (e.g. r01-r08 or r01,r03)")
    return out


def _expand(token: str, flag: str) -> list[str]:
    for i in (i for i, c in enumerate(token) if c == "-"):
        a, b = _NUMBERED.match(token[:i]), _NUMBERED.match(token[i + 1:])
        if a is None or b is None or a.group(1) != b.group(1):
            continue
        lo, hi = int(a.group(2)), int(b.group(2))
        if lo > hi:
            raise UserError(f"{flag}: range {token!r} runs backwards")
        if hi - lo >= 10_000:
            raise UserError(f"{flag}: range {token!r} names more than 10,000 robots")
        width = len(a.group(2))
        return [f"{a.group(1)}{n:0{width}d}" for n in range(lo, hi + 1)]
    return [token]


def default_fleet_size(robots: int, cores: int | None = None) -> int:
    """Robots per fleet process for one process per core: `robots / cores`, rounded up (at least 1)."""
    n = cores if cores is not None else (os.cpu_count() or 1)
    return max(1, -(-robots // max(1, n)))


def fleets_of(robots: list[str], size: int) -> dict[str, list[str]]:
    """The robots, in id order, in fleets of `size` named fleet1, fleet2, ... (UserError if size < 1)."""
    if size < 1:
        raise UserError(f"--fleet-size must be at least 1, not {size}")
    ids = sorted(robots)
    return {f"fleet{k + 1}": ids[i:i + size] for k, i in enumerate(range(0, len(ids), size))}


def parse_fleet(text: str, k: int) -> tuple[str, list[str]]:
    """One `keys --fleet` value, `[NAME=]SET` (the k-th flag given, 1-based): (fleet id, its robots); the id
    defaults to `fleet<k>`."""
    name, _, spec = text.rpartition("=")
    name = name.strip() or f"fleet{k}"
    if not valid_id(name):
        raise UserError(f"--fleet: {name!r} is not a valid fleet id (1-64 letters, digits, '_' or '-')")
    return name, robot_set(spec, "--fleet")
