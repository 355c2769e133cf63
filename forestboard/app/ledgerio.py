"""Opening ledger files for the CLI: every ledger problem becomes a UserError with one clear line.

Every command that reads a ledger opens it with the full verifying scan (`open_ledger`: each batch decoded and
its hashes recomputed, the file's records checked), so damage anywhere in the file is known before anything is
answered. A command then asks `answerable` for the version it needs: a version the verified chain covers is
answered (with one warning line when the file is damaged later on); a version beyond the first bad seq is one
line naming that seq and exit 3. Never a clean answer over a corrupt middle. The pictures and the Foxglove
scene read a ledger through `load_view`, under the same rule. A governor key to check authorship with is read
before the ledger (a bad key is one line whatever the ledger holds), and the signing library is loaded only
then. The wall-clock times of a run are read from its sidecar `<ledger>.run.json`, never from the ledger."""

from __future__ import annotations

import json
import os
import sys

import msgspec
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from forestboard.errors import UserError
from governor.events import MissionDeclared, decode_event, hazards_of, stress_of
from governor.state.books import Books
from governor.state.counts import counts_dict, mission_counts
from governor.state.clock import Clock
from governor.state.state import State
from ledger import LedgerError, MCAPStore, Recovery, open_ledger
from ledger.errors import CorruptLedger, LedgerFileMissing, LedgerUnwritable, NotALedger
from ledger.mcap.survey import FileSummary, survey
from replay.errors import ReplayError, VersionOutOfRange
from replay.facts import fork_records, ledger_facts
from replay.rebuild import Rebuilt, rebuild
from replay.views import MissionView, ViewError, build_view

if TYPE_CHECKING:
    from ledger.trust import SealVerifier
    from replay.authorship import Authorship, SealWalk

EXIT_DAMAGED = 3


def open_for_reading(path: str) -> tuple[MCAPStore, Recovery]:
    """Open `path` read-only after a full verifying scan: the store holds the file's verified prefix."""
    try:
        return open_ledger(path, "r")
    except LedgerFileMissing:
        raise UserError(f"{path}: no such file") from None
    except NotALedger as err:
        raise UserError(f"{path}: not a forestboard ledger ({err.reason})") from None
    except CorruptLedger as err:
        raise UserError(damage_line(path, err.recovery), EXIT_DAMAGED) from None
    except LedgerError as err:
        raise UserError(f"{path}: {err}") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not a ledger file") from None
    except PermissionError:
        raise UserError(f"{path}: permission denied") from None


def create_ledger(path: Path, batch_schema: bytes) -> MCAPStore:
    """A new ledger file at `path`, made atomically (never over another file: LedgerExists); a folder that
    cannot take it (read-only, no permission) is one line, exit 2."""
    try:
        return MCAPStore.create(path, batch_schema=batch_schema)
    except LedgerUnwritable as err:
        raise UserError(f"{path}: cannot write the ledger here ({err.reason})") from None


def make_folder(folder: Path) -> None:
    """Make `folder` (and its parents) for a default ledger path; one line, exit 2, when it cannot be made."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"{folder}: cannot make the folder for the ledger ({err.strerror or err}); choose "
                        f"another --ledger") from None


def damage_line(path: str, rec: Recovery) -> str:
    """One line: what is damaged, where, how much is intact."""
    where = f"seq {rec.first_bad_seq}" if rec.first_bad_seq is not None else "its end"
    at = f" (byte {rec.damage_offset})" if rec.damage_offset is not None else ""
    return f"{path}: ledger damaged at {where}{at}: {rec.reason}; {rec.intact_events} events intact"


def damaged(path: str, seq: int, reason: str | None) -> UserError:
    """The one-line error (exit 3) for a ledger whose chain is not valid from `seq` on."""
    return UserError(f"{path}: ledger damaged at seq {seq}: {reason}; {seq} events intact", EXIT_DAMAGED)


def answerable(path: str, rec: Recovery, version: int | None) -> None:
    """Raise (exit 3, one line) unless the verified chain covers `version` (None: the head of the file).
    When it does but the file is damaged after it, or was not closed, say so in one warning line."""
    bad = rec.first_bad_seq
    if bad is not None and (version is None or version > bad):
        raise UserError(damage_line(path, rec), EXIT_DAMAGED)
    if bad is not None:
        print(f"warning: {path}: ledger damaged from seq {bad} on ({rec.reason}); version {version} is verified",
              file=sys.stderr)
    elif rec.reason is not None:
        print(f"warning: {path}: {rec.reason}", file=sys.stderr)


def load_view(path: str, at: int | None = None, epoch: int | None = None) -> MissionView:
    """The view of the ledger at `path` (all of it, its first `at` events, or up to the end of `epoch`). A
    ledger damaged before the view's last event is UserError with exit 3."""
    view, damage = load_view_of_prefix(path, at, epoch)
    if damage is not None:
        raise UserError(damage, EXIT_DAMAGED)
    return view


def load_view_of_prefix(path: str, at: int | None = None, epoch: int | None = None) -> tuple[MissionView, str | None]:
    """Like `load_view`, but a damaged ledger asked for as a whole gives the view of its intact prefix and the
    damage line (the caller answers, then exits 3); None when the view is of the whole ledger asked for."""
    store, rec = open_for_reading(path)
    damaged = rec.first_bad_seq is not None
    with store:
        count = store.head().count
        if at is not None and at > count and not damaged:
            raise UserError(f"--at {at} is out of range: {path} holds versions 0..{count}")
        if at is not None and damaged and at > rec.intact_events:
            raise UserError(damage_line(path, rec), EXIT_DAMAGED)
        try:
            view = build_view(store.read(0, at), epoch=epoch)
        except ViewError as err:
            exit_code = EXIT_DAMAGED if damaged or "damaged" in str(err) else 2
            raise UserError(damage_line(path, rec) if damaged else f"{path}: {err}", exit_code) from None
        except LedgerError as err:
            text = str(err) if path in str(err) else f"{path}: {err}"
            raise UserError(f"ledger damaged: {text}", EXIT_DAMAGED) from None
    if damaged and (at is None and epoch is None):
        return view, damage_line(path, rec)
    if damaged:
        print(f"warning: {damage_line(path, rec)}; shown up to version {view.version}, before the damage",
              file=sys.stderr)
    return view, None


def prefix_warning(damage: str, what: str) -> None:
    """The warning line of an answer for the intact prefix of a damaged ledger (the command then exits 3)."""
    print(f"warning: {damage}; {what} the intact prefix", file=sys.stderr)


def rebuilt_or_error(path: str, rec: Recovery, store: MCAPStore, to: int | None, use_snapshots: bool = True) -> Rebuilt:
    """The state at `to`; a version past the intact prefix of a damaged file is the damage line (exit 3)."""
    try:
        return rebuild(store, to, use_snapshots=use_snapshots)
    except VersionOutOfRange as err:
        if rec.first_bad_seq is not None and err.version > rec.intact_events:
            raise UserError(damage_line(path, rec), EXIT_DAMAGED) from None
        raise UserError(str(err)) from None
    except ReplayError as err:
        raise UserError(str(err)) from None


def valid_state(path: str, rec: Recovery, store: MCAPStore, to: int | None) -> Rebuilt:
    """The state at `to` (None: the head) when the verified chain covers it and every event up to it applies;
    else one line naming the first bad seq (exit 3)."""
    if to is None or to >= 0:  # a negative version is bad input, said by the rebuild
        answerable(path, rec, to)
    result = rebuilt_or_error(path, rec, store, to)
    if not result.valid:
        assert result.first_bad_seq is not None
        raise damaged(path, result.first_bad_seq, result.reason)
    return result


def trusted_key(keys: str | None, pubkey: str | None) -> SealVerifier | None:
    """The governor key given with --keys/--pubkey, read before the ledger (a bad key is one line and exit 2
    whatever the ledger holds); None when no key was given."""
    given = keys if keys is not None else pubkey
    if given is None:
        return None
    from ledger.trust import KeyDir, SealVerifier, TrustError  # the signing library, only when a key is given

    if keys is not None and not Path(keys).is_dir():
        raise UserError(f"{keys}: no such key directory (make one with `forestboard keys`)")
    try:
        return KeyDir(keys).verifier() if keys is not None else SealVerifier.load(given)
    except TrustError as err:
        raise UserError(str(err)) from None


def seal_walk(store: MCAPStore, verifier: SealVerifier | None) -> SealWalk | None:
    """The walk that checks every event is covered by a seal of `verifier`'s key; None without a key."""
    if verifier is None:
        return None  # the seals are not even decoded into signatures: no signing library is loaded
    from replay.authorship import SealWalk  # it loads the signing library

    return SealWalk(store.seals(), verifier)


def sidecar_time(ledger_path: str, key: str = "decision_time_s") -> float | None:
    """`key` (decision_time_s, proposal_time_s) from the run sidecar `<ledger>.run.json` (wall-clock never
    enters the ledger), if any."""
    side = Path(ledger_path + ".run.json")
    if not side.exists():
        return None
    try:
        value = json.loads(side.read_text(encoding="utf-8")).get(key)
    except (OSError, ValueError, AttributeError) as err:
        raise UserError(f"{side}: not a run sidecar ({err})") from None
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UserError(f"{side}: {key} must be a number, got {value!r}")
    return float(value)


def file_info(path: str) -> dict[str, Any]:
    """What `forestboard info` shows of any file: a ledger's `ledger_info`; for another MCAP file (a Foxglove
    export, a recording), its channels with their message counts and schemas and `ledger` False; UserError for
    anything that is not MCAP."""
    try:
        return ledger_info(path)
    except UserError as err:
        if "not a forestboard ledger" not in str(err):
            raise
        why = str(err).split("(", 1)[-1].rstrip(")")
        try:
            found = survey(path)
        except NotALedger:
            raise err from None
        except OSError as os_err:
            raise UserError(f"{path}: cannot read ({os_err.strerror or os_err})") from None
    return {"path": path, "ledger": False, "size_bytes": os.path.getsize(path), "mcap": _mcap(found),
            "note": f"not a forestboard ledger: {why}"}


def end_reason(path: str) -> str | None:
    """Why the mission of the ledger at `path` ended (its mission-ended event), None when it did not."""
    store, _ = open_for_reading(path)
    with store:
        return ledger_facts(store).ended_reason


def _mcap(found: FileSummary) -> dict[str, Any]:
    out: dict[str, Any] = msgspec.to_builtins(found)
    if found.start_ns is not None and found.end_ns is not None:
        out["duration_s"] = (found.end_ns - found.start_ns) / 1e9
    return out


def ledger_info(path: str) -> dict[str, Any]:
    """What `forestboard info` shows of the ledger at `path`: its mission, size, counts, snapshots, seals and
    whether its chain is intact (where it is damaged, and why)."""
    store, rec = open_for_reading(path)
    with store:
        facts = ledger_facts(store)
        result = rebuild(store)
        snapshots = [v for v, _ in store.snapshots() if v <= store.head().count]
        seals = store.seal_keys()
        decl = _declared(store)
        forked = fork_records(store)
    state = result.state
    if isinstance(state, State):  # before the declaration (an empty or damaged ledger) every count is zero
        m = state.mission
        mission: dict[str, Any] | None = {"id": m.mission, "scenario": m.scenario, "seed": m.seed,
                                          "method": m.method, **decl}
        tick_s, clock, books = m.params.tick_s, state.clock, state.books
        robots, nodes = state.board.robots, state.forest.nodes
    else:
        mission, tick_s, clock, books, robots, nodes = None, 1.0, Clock(), Books(), {}, {}
    bad = rec.first_bad_seq if rec.first_bad_seq is not None else result.first_bad_seq
    reason = rec.reason if rec.first_bad_seq is not None else result.reason
    out: dict[str, Any] = {
        "path": path,
        "ledger": True,
        "size_bytes": os.path.getsize(path),
        "mission": mission,
        "start_s": 0.0,
        "end_s": clock.tick * tick_s,
        "simulated_s": clock.tick * tick_s,
        "ticks": clock.tick,
        "epochs": books.epochs,
        "ended": clock.ended,
        "ended_reason": facts.ended_reason,
        "mcap": _mcap(survey(path)),
        "events": facts.events,
        "events_per_kind": facts.kinds,
        "commits": books.commits,
        "verdicts": facts.verdicts,
        "verdicts_rejected": facts.proposals_rejected,
        "robots": sorted(robots),
        "nodes": len(nodes),
        "counts": counts_dict(mission_counts(state)),
        "rejected_proposals": facts.proposals_rejected,
        "snapshots": {"count": len(snapshots), "versions": snapshots},
        "head_hash": result.head_hash,
        "forked": forked,
        "signed_by": {"checked": False, "seals": sum(seals.values()), "keys": dict(sorted(seals.items()))},
        "chain": {"intact": bad is None, "first_bad_seq": bad, "reason": reason,
                  "note": rec.reason if bad is None else None},
    }
    return out


def mission_end(path: str | os.PathLike[str]) -> str | None:
    """Why the mission of the (whole, closed) ledger at `path` ended: its MissionEnded reason; None without one."""
    from governor.events import MissionEnded

    with MCAPStore.open(path, "r") as store:
        count = store.head().count
        last = next(iter(store.read(count - 1, count)), None) if count else None
    event = decode_event(bytes(last.payload)) if last is not None else None
    return event.reason or "done" if isinstance(event, MissionEnded) else None


def _declared(store: MCAPStore) -> dict[str, Any]:
    """The declared stress level and hazard mode (empty when the first event is not a declaration)."""
    first = next(iter(store.read(0, 1)), None)
    try:
        decl = None if first is None else decode_event(bytes(first.payload))
    except ValueError:
        return {}
    if not isinstance(decl, MissionDeclared):
        return {}
    return {"stress": stress_of(decl), "hazards": hazards_of(decl)}


@dataclass(frozen=True)
class Replayed:
    """What `forestboard replay` found: the summary it prints, the rebuild, the authorship (None without a
    key), the seals the ledger holds by key, and the damage in one line (None when the ledger is valid)."""

    summary: dict[str, Any]
    rebuilt: Rebuilt
    authorship: Authorship | None
    held: dict[str, int]
    damage: str | None


def replay_ledger(path: str, to: int | None, use_snapshots: bool, verifier: SealVerifier | None) -> Replayed:
    """Verify the chain of the ledger at `path` (and its authorship with `verifier`) and rebuild it at `to`."""
    from ledger.chain import verify_chain

    store, rec = open_for_reading(path)
    with store:
        held = store.seal_keys()
        walk = seal_walk(store, verifier)
        check = verify_chain(walk.watch(store.read()) if walk is not None else store.read())
        result = rebuilt_or_error(path, rec, store, to, use_snapshots)
        forked = fork_records(store, to)
    authorship = walk.result(check.valid_count) if walk is not None else None
    first_bad = rec.first_bad_seq if rec.first_bad_seq is not None else check.first_bad_seq
    if first_bad is None and not result.valid:
        first_bad = result.first_bad_seq
    valid = first_bad is None and result.valid
    summary = {
        "events": rec.intact_events if rec.first_bad_seq is not None else check.valid_count,
        "version": result.version,
        "head_hash": result.head_hash,
        "state_digest": result.state_digest,
        "valid": valid,
        "first_bad_seq": first_bad,
        "forked": forked,
        "authorship": authorship.as_dict() if authorship is not None else _unchecked(held),
        "mission_ended": _ended(result),
    }
    damage = None
    if not valid:
        reason = check.reason if check.first_bad_seq is not None else result.reason
        damage = damage_line(path, rec) if rec.first_bad_seq is not None else (
            f"{path}: ledger invalid at seq {first_bad}: {reason}; {first_bad} events intact")
    return Replayed(summary, result, authorship, held, damage)


def _ended(result: Rebuilt) -> bool | None:
    """Whether the mission had ended at the rebuilt version (None before the declaration)."""
    return result.state.clock.ended if isinstance(result.state, State) else None


def _unchecked(held: dict[str, int]) -> dict[str, Any]:
    """The authorship entry of a replay without a key: the seals held, unchecked."""
    return {"checked": False, "seals": sum(held.values()), "keys": sorted(held)}
