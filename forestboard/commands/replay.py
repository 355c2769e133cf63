"""`forestboard replay`, `audit` and `diff`: verify a ledger, rebuild state at a version, inspect and compare.

The replay layer is imported inside the handlers, and the auditor (which regenerates scenario truth with the
scenario generators and scipy) only for `audit --metrics`, so the commands that only read a ledger start fast."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

from forestboard.app.ledgerio import (
    EXIT_DAMAGED,
    damage_line,
    damaged,
    open_for_reading,
    prefix_warning,
    rebuilt_or_error,
    replay_ledger,
    sidecar_time,
    trusted_key,
    valid_state,
)
from forestboard.app.gating import EXIT_GATED, FAIL_ON_HELP, fail_on, gate, gate_line
from forestboard.errors import UserError
from governor.state.counts import states_line
from replay.auditor.metrics import Metrics, metrics_dict  # numbers only: the auditor itself loads on demand
from governor.state.state import State
from replay.facts import fork_line, fork_records

if TYPE_CHECKING:
    from ledger import MCAPStore, Recovery
    from replay.authorship import Authorship
    from replay.rebuild import Rebuilt


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    _register_replay(sub)
    _register_audit(sub)
    _register_diff(sub)


def _register_replay(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "replay",
        help="verify a ledger's hash chain and rebuild the mission state",
        description=(
            "Verify every event of LEDGER (hash chain, decodable events that apply in order) and rebuild the task "
            "forest and blackboard at version V (default: the head) from the newest trusted snapshot plus a fold "
            "of the tail. With --keys or --pubkey, also prove authorship: every event must be covered by a valid "
            "seal of the governor's key stored in the ledger. "
            f"Exit 0 when the ledger is valid (and, with a key, every event is signed), {EXIT_DAMAGED} when it is "
            "damaged or an event's authorship is not proven (one line says where: the first seq not covered), "
            "2 for bad input."
        ),
    )
    p.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap)")
    p.add_argument("--to", type=int, metavar="V", help="rebuild the state after V events (default: all)")
    p.add_argument("--no-snapshots", action="store_true", help="fold every event from the start")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    trust = p.add_mutually_exclusive_group()
    trust.add_argument("--keys", metavar="DIR",
                       help="key directory or any bundle of it (forestboard keys): trust its governor-signing.pub")
    trust.add_argument("--pubkey", metavar="FILE", help="trust this governor public key (PEM)")
    p.set_defaults(handler=_replay)


def _register_audit(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    a = sub.add_parser(
        "audit",
        help="the mission state at one version: nodes, robots, locks, constraints, ECT",
        description=(
            "Rebuild the state of LEDGER at version V and print node-state counts, robots (pose, energy, trace), "
            "locks, constraints with their status, repairs and the derived ECT; with --node, that node's "
            "provenance (every event, proposal and verdict that touched it). The whole file is verified first: "
            f"a version the intact chain does not cover is one line naming the first bad seq and exit {EXIT_DAMAGED} "
            "(a version below the damage is answered, with a warning that the ledger is damaged after it); "
            "2 for bad input."
        ),
    )
    a.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap)")
    when = a.add_mutually_exclusive_group()
    when.add_argument("--at", type=int, metavar="V", help="version to audit: the state after V events (default: the head)")
    when.add_argument("--epoch", type=int, metavar="E", help="audit the state at the end of epoch E")
    a.add_argument("--node", metavar="ID", help="print this node's provenance")
    a.add_argument("--nodes", action="store_true", help="list every node id with its state and owner")
    a.add_argument("--proposal", metavar="ID", help="explain one proposal: claims, verdicts, what won instead")
    a.add_argument("--json", action="store_true", help="print one JSON object")
    a.add_argument(
        "--metrics",
        action="store_true",
        help=(
            "print the paper's metrics, every commitment checked against scenario truth regenerated from the "
            "declaration (decision and proposal time from LEDGER.run.json's \"decision_time_s\" and "
            "\"proposal_time_s\" when that file exists); a damaged ledger is audited up to its damage (the intact "
            f"prefix), with a warning, and exits {EXIT_DAMAGED}"
        ),
    )
    a.add_argument("--fail-on", metavar="COUNTS", help=FAIL_ON_HELP + " (the metrics are computed for it, shown "
                                                                      "only with --metrics)")
    a.set_defaults(handler=_audit)


def _register_diff(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    d = sub.add_parser(
        "diff",
        help="what changed between two versions",
        description=(
            "Rebuild LEDGER at versions V1 and V2 and list what changed, record group by record group: + added, "
            f"- removed, ~ changed (only the fields that changed). Exit {EXIT_DAMAGED} when the intact chain does "
            "not cover both versions, 2 for bad input."
        ),
    )
    d.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap)")
    d.add_argument("v1", type=int, metavar="V1", help="the version to compare from")
    d.add_argument("v2", type=int, metavar="V2", help="the version to compare to")
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.set_defaults(handler=_diff)


def _replay(args: argparse.Namespace) -> int:
    found = replay_ledger(args.ledger, args.to, not args.no_snapshots, trusted_key(args.keys, args.pubkey))
    out, result, authorship = found.summary, found.rebuilt, found.authorship
    for note in result.snapshots_ignored:
        print(f"warning: {note} (ignored)", file=sys.stderr)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"events       {out['events']}")
        print(f"version      {out['version']}")
        print(f"head hash    {out['head_hash']}")
        print(f"state digest {out['state_digest']}")
        print(f"snapshot     {result.snapshot_used if result.snapshot_used is not None else 'none (full fold)'}")
        print(f"valid        {'yes' if out['valid'] else 'NO'}")
        for f in out["forked"]:
            print(f"forked       {fork_line(f)}")
        print(f"mission      {_ended_line(out, result)}")
        print(_authorship_line(authorship, found.held))
    if authorship is not None and not authorship.proven:
        print(f"forestboard replay: {args.ledger}: authorship not proven: {authorship.reason}", file=sys.stderr)
    if found.damage is not None:
        print(f"forestboard replay: {found.damage}", file=sys.stderr)
        return EXIT_DAMAGED
    return 0 if authorship is None or authorship.proven else EXIT_DAMAGED


def _ended_line(out: dict[str, Any], result: Rebuilt) -> str:
    """Whether the mission ended by this version: a ledger that stops without its end (a run interrupted, killed,
    or still being written) says so."""
    ended = out["mission_ended"]
    if ended is None:
        return "not declared at this version"
    if ended:
        return "ended"
    assert isinstance(result.state, State)
    clock = result.state.clock
    if out["version"] < out["events"]:
        return f"running at version {out['version']} (epoch {clock.epoch}, tick {clock.tick})"
    return (f"DID NOT END: the ledger stops in epoch {clock.epoch} (tick {clock.tick}) without the mission's end "
            "(interrupted, killed, or still being written)")


def _authorship_line(authorship: Authorship | None, held: dict[str, int]) -> str:
    if authorship is None:
        n = sum(held.values())
        by = (f"{n} seals by key{'s' if len(held) > 1 else ''} " + ", ".join(f"{k[:16]}…" for k in sorted(held))
              if n else "no seals")
        return f"authorship: not checked (no --keys/--pubkey given); the ledger holds {by}"
    if not authorship.proven:
        return f"authorship: NOT proven from seq {authorship.first_uncovered} on"
    if authorship.events == 0:
        return "authorship: the ledger holds no events to sign"
    note = f" ({authorship.bad_seals} other seals ignored: {authorship.first_bad_seal})" if authorship.bad_seals else ""
    return (f"authorship: every event 0..{authorship.events - 1} is signed by the governor key "
            f"{authorship.key[:16]}…{note}")


def _audit(args: argparse.Namespace) -> int:
    from replay.provenance import node_history
    from replay.sources import accounts
    from replay.summary import audit_summary, node_list

    gates = fail_on(getattr(args, "fail_on", None))
    store, rec = open_for_reading(args.ledger)
    with store:
        version = _audit_version(args, store, rec)
        prefix = args.metrics and version is None and rec.first_bad_seq is not None
        if prefix and not rec.intact_events:
            raise UserError(damage_line(args.ledger, rec), EXIT_DAMAGED)  # not even the declaration is intact
        result = (rebuilt_or_error(args.ledger, rec, store, rec.first_bad_seq) if prefix
                  else valid_state(args.ledger, rec, store, version))
        forked = fork_records(store, result.version)
        if args.metrics:
            code = _print_metrics(args, store, result, gates, forked)
            if prefix:  # the metrics of the intact prefix of a damaged ledger: said, and exit 3
                prefix_warning(damage_line(args.ledger, rec), f"the metrics are for versions 0..{result.version},")
                return EXIT_DAMAGED
            return code
        failed = gate(metrics_dict(_audited(args, store, result)), gates) if gates else []
        history = node_history(store, args.node, result.version) if args.node else None
        events = _events(store, result.version) if args.json or args.proposal else None
    nodes = result.state.forest.nodes if isinstance(result.state, State) else {}  # none before the declaration
    if args.node and args.node not in nodes and not history:
        raise UserError(f"no node {args.node!r} at version {result.version} (list them with --nodes)")
    if args.proposal:
        return _print_proposal(args, events or [])
    out = audit_summary(result.state)
    out["forked"] = forked
    if args.nodes:
        out["node_list"] = node_list(result.state) if isinstance(result.state, State) else {}
    if events is not None:
        out["sources"] = accounts(events)
    if history is not None:
        node = nodes.get(args.node)
        out["node"] = {
            "id": args.node,
            "state": node.state.value if node else None,
            "history": [{"seq": h.seq, "kind": h.kind, "summary": h.summary} for h in history],
        }
    if args.json:
        print(json.dumps(out))
    else:
        _print_audit(out)
    return _gated(failed)


def _gated(failed: list[str]) -> int:
    if failed:
        print(gate_line("audit", failed), file=sys.stderr)
        return EXIT_GATED
    return 0


def _audit_version(args: argparse.Namespace, store: MCAPStore, rec: Recovery) -> int | None:
    """The version `--at` or `--epoch` names (None: the head)."""
    if args.epoch is None:
        return args.at  # type: ignore[no-any-return]
    from replay.facts import epoch_end_version

    version = epoch_end_version(store, args.epoch)
    if version is not None:
        return version
    if rec.first_bad_seq is not None:
        raise UserError(damage_line(args.ledger, rec), EXIT_DAMAGED)
    raise UserError(f"epoch {args.epoch} never ended in this ledger")


def _audited(args: argparse.Namespace, store: MCAPStore, result: Rebuilt) -> Metrics:
    """The independent auditor's metrics at the audited version (one line, exit 3, past the damage)."""
    from replay.auditor.auditor import audit_ledger
    from replay.errors import ReplayError

    try:
        m = audit_ledger(store, to=result.version, decision_time_s=sidecar_time(args.ledger))
    except ReplayError as err:
        raise UserError(f"{args.ledger}: {err}") from None
    if not m.valid:
        raise damaged(args.ledger, m.version, m.reason)
    return m


def _print_metrics(args: argparse.Namespace, store: MCAPStore, result: Rebuilt, gates: tuple[str, ...],
                   forked: list[Any]) -> int:
    from replay.auditor.metrics import metrics_table

    proposal_time = sidecar_time(args.ledger, "proposal_time_s")
    m = _audited(args, store, result)
    failed = gate(metrics_dict(m), gates)
    if args.json:
        print(json.dumps({"version": result.version, "state_digest": result.state_digest, **metrics_dict(m),
                          "proposal_time_s": proposal_time, "forked": forked}))
        return _gated(failed)
    print(f"version {result.version}  digest {result.state_digest}")
    for f in forked:
        print(fork_line(f))
    for line in metrics_table(m):
        print(line)
    print(f"proposal time (s)  {'-' if proposal_time is None else f'{proposal_time:.3f}'}")
    return _gated(failed)


def _events(store: Any, stop: int) -> list[Any]:
    from governor.events import decode_event

    return [decode_event(env.payload) for env in store.read(0, stop)]


def _print_proposal(args: argparse.Namespace, events: list[Any]) -> int:
    from replay.sources import explain, explain_lines

    story = explain(events, args.proposal)
    if story is None:
        raise UserError(f"no proposal {args.proposal!r} in the ledger")
    print(json.dumps(story) if args.json else "\n".join(explain_lines(story)))
    return 0


def _print_audit(out: dict[str, Any]) -> None:
    m = out["mission"]
    print(f"version {out['version']}  digest {out['state_digest']}")
    if m:
        print(f"mission {m['id']}  scenario {m['scenario']}  seed {m['seed']}  method {m['method']}")
    print(f"epoch {out['epoch']}  tick {out['tick']}  commits {out['commits']}  ended {out['ended']}")
    for f in out["forked"]:
        print(fork_line(f))
    cnt = out["counts"]
    print(f"task nodes {cnt['task_nodes']}: completed {cnt['completed']} of {cnt['task_nodes']}  (by state: "
          f"{states_line(cnt['task_states'])})")
    if cnt["surveys_and_scouts"]:
        print(f"surveys and scouts {cnt['surveys_and_scouts']} (not mission work), by state: "
              f"{states_line(cnt['survey_states'])}")
    print(f"disturbances {cnt['disturbances']}  inputs rejected {cnt['inputs_rejected']}")
    for rid, r in out["robots"].items():
        trace = ", ".join(e["node"] for e in r["trace"]) or "-"
        print(f"robot {rid:>6}  ({r['x']:.1f}, {r['y']:.1f})  energy {r['energy']:.1f}  {r['status']:<8} trace {trace}")
    for res, held in out["locks"].items():
        print(f"lock  {res}: " + ", ".join(f"{h['node']} [{h['start']},{h['end']})" for h in held))
    for cid, c in out["constraints"].items():
        print(f"constraint {cid}: {c['type']} {c['status']} from {c['source']}")
    if out["failed_checks"]:
        print(f"failed checks {cnt['failed_checks']}: " + "  ".join(f"{k} {v}" for k, v in out["failed_checks"].items()))
    for nid, n in out.get("node_list", {}).items():
        print(f"node  {nid:<28} {n['state']:<10} " + (",".join(n["owner"]) or "-") + ("" if n["executable"] else
                                                                                          "  (composite)"))
    if out["ect"]:
        e = out["ect"]
        print(f"ect   units {e['units']}  " + "  ".join(f"{k} {v}" for k, v in e["edges"].items()))
    if "node" in out:
        n = out["node"]
        print(f"\nnode {n['id']} ({n['state']}):")
        for h in n["history"]:
            print(f"  seq {h['seq']:>7}  {h['kind']:<18} {h['summary']}")


def _diff(args: argparse.Namespace) -> int:
    from replay.diff import diff_lines, diff_states

    store, rec = open_for_reading(args.ledger)
    with store:
        hi = valid_state(args.ledger, rec, store, max(args.v1, args.v2))
        lo = rebuilt_or_error(args.ledger, rec, store, min(args.v1, args.v2))
    a, b = (lo, hi) if args.v1 <= args.v2 else (hi, lo)
    if not (isinstance(a.state, State) and isinstance(b.state, State)):
        raise UserError("version 0 is before the mission's declaration: diff from version 1")
    out = diff_states(a.state, b.state)
    if args.json:
        print(json.dumps(out, default=str))
        return 0
    for line in diff_lines(out):
        print(line)
    return 0
