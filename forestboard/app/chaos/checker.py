"""The independent checker: it judges a chaos run from what the run left on disk and nothing else — the ledger,
the schedule, the participants' exit codes — never the governor's memory (Jepsen's checker reads the history
afterwards). The ledger is read through the project's own offline commands (`replay --keys`, `audit`), as any
third party would, and the head is compared with an unfaulted in-process run of the same mission.

Properties (each violation names the schedule, the fault, the event and its seq where there is one):

- ended: the ledger ends with MissionEnded, the governor exited 0, the run did not hang past its bound;
- verifies: the chain verifies and every event is covered by a valid governor seal (`replay --keys`);
- audit: 0 knowable invalid commitments, 0 lock violations, 0 duplicates;
- lost-justified: every RobotLost names a robot a fault could really take away for longer than the grace
  (killed, or paused, cut or stalled at least the grace); a router or governor fault never justifies one;
- lockstep: a run in which nobody was lost ends with the unfaulted run's head, byte for byte;
- robots-exit: every robot no fault touched exited 0 when the mission ended;
- replica-prefix: every head a robot reported when it stopped (`head-ID.json`) is a prefix of the governor's
  ledger: its count at most the ledger's, its hash the ledger's at that seq."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from forestboard.app.chaos.campaign import Outcome
from forestboard.app.chaos.schedule import Schedule

GRACE_S = 2.0  # the governor's default --grace
PROPERTIES = ("ended", "verifies", "audit", "lost-justified", "lockstep", "robots-exit", "replica-prefix")


@dataclass(frozen=True)
class Violation:
    """One property that did not hold."""

    prop: str
    schedule: int
    fault: str
    event: str
    seq: int | None
    detail: str

    def line(self) -> str:
        """The violation in one line."""
        at = f" {self.event} seq {self.seq}" if self.seq is not None else ""
        return f"schedule {self.schedule}: {self.prop} violated ({self.fault}){at}: {self.detail}"


def _cli(*args: str) -> dict[str, object]:
    done = subprocess.run([sys.executable, "-m", "forestboard", *args], capture_output=True, text=True, timeout=300)
    try:
        return dict(json.loads(done.stdout))
    except json.JSONDecodeError:
        return {"valid": False, "reason": done.stderr.strip()[-200:] or f"exit {done.returncode}"}


def _events(ledger: Path) -> list[tuple[int, str, object]]:
    from governor.events import decode_event
    from ledger import LedgerError, open_ledger

    try:
        store, _rec = open_ledger(ledger, "r")
    except (LedgerError, OSError):
        return []
    with store:
        return [(e.seq, e.kind, decode_event(bytes(e.payload))) for e in store.read(0, store.head().count)]


def _justifies(schedule: Schedule, robot: str) -> str | None:
    """The fault that could take `robot` away past the grace, if any."""
    for f in schedule.faults:
        if f.target == robot and (f.kind == "kill" or (f.kind in ("pause", "partition", "stall")
                                                      and f.duration_s >= GRACE_S)):
            return f.describe()
    return None


@dataclass
class Verdict:
    """The checker's judgement of one run: its violations and the audit's metrics of its ledger."""

    violations: list[Violation] = field(default_factory=list)
    metrics: dict[str, object] = field(default_factory=dict)
    lost: list[str] = field(default_factory=list)


def check(schedule: Schedule, index: int, outcome: Outcome, keys: Path, unfaulted: dict[int, str]) -> Verdict:
    """Judge one run (`unfaulted`: seq → hash of the unfaulted run's ledger)."""
    from governor.events import MissionEnded, RobotLost

    verdict = Verdict()
    out = verdict.violations

    def bad(prop: str, detail: str, fault: str = "-", event: str = "", seq: int | None = None) -> None:
        out.append(Violation(prop, index, fault, event, seq, detail))

    faults = "; ".join(f.describe() for f in schedule.faults)
    evs = _events(outcome.ledger)
    last = evs[-1] if evs else (None, "", None)
    if outcome.hung or not isinstance(last[2], MissionEnded) or outcome.exits.get("governor") != 0:
        bad("ended", f"hung={outcome.hung}, governor exit {outcome.exits.get('governor')}", faults, last[1], last[0])
    replay = _cli("replay", str(outcome.ledger), "--keys", str(keys), "--json")
    auth = replay.get("authorship")
    if not replay.get("valid") or not (isinstance(auth, dict) and auth.get("proven")):
        why = replay.get("reason") or (auth.get("reason") if isinstance(auth, dict) else "no authorship")
        first_bad = replay.get("first_bad_seq")
        bad("verifies", str(why), faults, seq=first_bad if isinstance(first_bad, int) else None)
    audit = verdict.metrics = _cli("audit", str(outcome.ledger), "--metrics", "--json")
    for key in ("invalid_knowable", "lock_violations", "duplicates"):
        if audit.get(key) != 0:
            bad("audit", f"{key} = {audit.get(key)}", faults)
    lost = [(seq, ev) for seq, _k, ev in evs if isinstance(ev, RobotLost)]
    verdict.lost = [ev.robot for _seq, ev in lost]
    for seq, ev in lost:
        if _justifies(schedule, ev.robot) is None:
            bad("lost-justified", f"{ev.robot} lost at epoch {ev.epoch}, no fault took it away past the grace",
                faults, "robot-lost", seq)
    if not lost and evs:
        _check_lockstep(evs, outcome.ledger, unfaulted, faults, bad)
    touched = {f.target for f in schedule.faults}
    for name, code in sorted(outcome.exits.items()):
        if name not in ("governor", "router") and name not in touched and code != 0:
            bad("robots-exit", f"robot {name} exited {code}", faults)
    _check_replicas(outcome.ledger.parent, {seq: kind for seq, kind, _ev in evs}, ledger_hashes(outcome.ledger), faults,
                    bad)
    return verdict


def ledger_hashes(ledger: Path) -> dict[int, str]:
    """seq → hash of every event of `ledger` ({} when it cannot be read)."""
    from ledger import LedgerError, open_ledger

    try:
        store, _rec = open_ledger(ledger, "r")
    except (LedgerError, OSError):
        return {}
    with store:
        return {e.seq: e.hash for e in store.read(0, store.head().count)}


def _check_replicas(where: Path, kinds: dict[int, str], hashes: dict[int, str], faults: str,
                    bad: Callable[..., None]) -> None:
    """Report every robot's replica head (head-ID.json in `where`) that is not a prefix of the ledger."""
    for path in sorted(where.glob("head-*.json")):
        head = json.loads(path.read_text())
        count, robot = int(head["count"]), head["participant"]
        if count == 0:
            continue
        if hashes.get(count - 1) != head["hash"]:
            bad("replica-prefix", f"robot {robot}'s replica of {count} events ends in {head['hash'][:16]}, "
                                  f"not the ledger's", faults, kinds.get(count - 1, "beyond the head"), count - 1)


def _check_lockstep(evs: list[tuple[int, str, object]], ledger: Path, unfaulted: dict[int, str], faults: str,
                    bad: Callable[..., None]) -> None:
    """Report the first seq where the run's ledger leaves the unfaulted run's."""
    kinds = {seq: kind for seq, kind, _ev in evs}
    hashes = [(seq, kinds[seq], h) for seq, h in sorted(ledger_hashes(ledger).items())]
    for seq, kind, h in hashes:
        if unfaulted.get(seq) != h:
            bad("lockstep", "the ledger leaves the unfaulted run's here", faults, kind, seq)
            return
    if len(hashes) != len(unfaulted):
        bad("lockstep", f"{len(hashes)} events, the unfaulted run has {len(unfaulted)}", faults)
