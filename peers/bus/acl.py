"""Who may do what on the bus, as plain Zenoh config dicts (no zenoh import: `peers.bus.zenoh` loads them).

Three things are built here, one function each, all pure:

- `tls_section`: the `transport/link/tls` settings of one participant — the site CA as the only root, that
  participant's certificate and key for both directions, mutual TLS, and the server's name checked against its
  certificate on connect (only a listener's certificate names hosts, so only the router or the governor passes).
  Files are named as given — relative to the config's own folder in a bundle — and
  `peers.bus.zenoh.keyed_config` resolves them when it loads the file, so a bundle works wherever it is copied.
- `access_control`: the rules (default deny) that give the key space's "who writes" column teeth. Subjects are the
  certificates' common names, i.e. participant ids. Zenoh checks a message against a rule when the rule's key
  expression *includes* the message's key expression (a rule on `fb/m/in/**` covers a subscriber declared on
  `fb/m/in/*/*`; partial overlap is no match and falls to the default, deny). Directions are as Zenoh sees them
  from the session that enforces the rules: **ingress** is what a subject sends in (`put`, `declare_subscriber`,
  `query`, `declare_queryable`, `reply`, `liveliness_token`, ...), **egress** what that session delivers to it
  (`put` to its subscriber, `reply` to its query, `query` to its queryable, `liveliness_token` to its watch).
- `participant_config`: one participant's whole config (mode, endpoints, no scouting, TLS, and for the router
  and the governor the access control) — what `forestboard keys` writes to `<id>.json5`.

The permissions (`<M>` is the mission key chunk, see `mission_expr`):

| subject   | may                                                                                              |
| everyone  | subscribe to `fb/<M>/ledger` and be delivered its puts; query `fb/<M>/ledger/range`, get replies  |
| governor  | put on `fb/<M>/ledger`; declare and answer the queryable `fb/<M>/ledger/range`; subscribe to       |
|           | `fb/<M>/in/**` and watch `fb/<M>/alive/*` (delivered their puts and tokens)                      |
| robot r   | put on `fb/<M>/in/r/*`; hold the token `fb/<M>/alive/r`                                          |
| source s  | put on `fb/<M>/in/s/proposal`; hold the token `fb/<M>/alive/s` (sources join the epoch barrier)   |
| fleet f   | for each robot r of f's set, exactly what robot r may: put on `fb/<M>/in/r/*`, hold `fb/<M>/alive/r` |
| router    | (on the governor's own session, when the governor is a router's client) forward what robots and  |
|           | sources may send, and receive what the governor sends; never put on the ledger or answer range   |

A fleet (many robots in one process, peers/robot/fleet.py) holds one certificate, its own id, and its rules
name each robot of its set, no more: it cannot write for a robot outside its set. A robot of a fleet has no
certificate of its own.

Everything else is denied: a robot cannot put on another robot's keys or on the ledger, nor answer the range
queryable; a participant without a certificate from the site CA does not get a session at all (TLS refuses it).

Mission chunk without a method: a key directory made for a scenario and seed but no method serves every method
of that mission, so `<M>` is `<scenario>-<seed>-$*` (a sub-chunk wildcard: `$*` matches any characters within
one chunk). Zenoh 1.10's access control accepts it and matches concrete keys against it like any key
expression (tests/bus/test_bus_tls_acl.py proves both: a put on `fb/factory-42-ours/ledger` is allowed for the
governor and denied for a robot under `fb/factory-42-$*/ledger`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

ROLES = ("router", "governor", "robot", "source", "fleet")
DEFAULT_HOSTS = ("localhost", "127.0.0.1")


def mission_expr(scenario: str, seed: int, method: str | None) -> str:
    """The mission key chunk the rules are written for: the mission id, or every method's with `$*`."""
    from peers.convert import mission_id

    if method is not None:
        return mission_id(scenario, seed, method)
    return f"{scenario}-{seed}-$*"


def tls_section(ca: str | Path, cert: str | Path, key: str | Path) -> dict[str, Any]:
    """`transport/link/tls` for a participant holding `cert`/`key`, trusting only the site CA `ca`."""
    return {
        "root_ca_certificate": str(ca),
        "listen_certificate": str(cert),
        "listen_private_key": str(key),
        "connect_certificate": str(cert),
        "connect_private_key": str(key),
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }


def _rule(rid: str, flow: str, messages: Sequence[str], key_exprs: Sequence[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": [flow], "messages": list(messages),
            "key_exprs": list(key_exprs)}


def _everyone_rules(m: str) -> list[dict[str, Any]]:
    """Reading the ledger; and being told that the governor listens to inputs and serves the range — a client's
    publisher sends only once it has been told of a matching subscriber (without this rule a robot's feedback
    publisher stays silent)."""
    ledger, rng = f"fb/{m}/ledger", f"fb/{m}/ledger/range"
    return [
        _rule("read-ledger-in", "ingress", ["declare_subscriber", "query"], [ledger, rng]),
        _rule("read-ledger-out", "egress", ["put", "reply"], [ledger, rng]),
        _rule("told-of-governor", "egress", ["declare_subscriber", "declare_queryable"], [f"fb/{m}/in/**", rng]),
    ]


def _governor_rules(m: str) -> list[dict[str, Any]]:
    ledger, rng, inputs, alive = f"fb/{m}/ledger", f"fb/{m}/ledger/range", f"fb/{m}/in/**", f"fb/{m}/alive/*"
    return [
        _rule("governor-in", "ingress", ["put"], [ledger]),
        _rule("governor-readers-out", "egress", ["declare_subscriber"], [ledger]),
        _rule("governor-serve-in", "ingress", ["declare_queryable", "reply"], [rng]),
        _rule("governor-serve-out", "egress", ["query"], [rng]),
        _rule("governor-watch-in", "ingress", ["declare_subscriber"], [inputs]),
        _rule("governor-watch-alive-in", "ingress", ["declare_liveliness_subscriber", "liveliness_query"], [alive]),
        _rule("governor-watch-out", "egress", ["put"], [inputs]),
        _rule("governor-watch-alive-out", "egress", ["liveliness_token"], [alive]),
    ]


def _robot_rules(m: str, rid: str) -> list[dict[str, Any]]:
    return [_rule(f"robot-{rid}", "ingress", ["put"], [f"fb/{m}/in/{rid}/*"]),
            _rule(f"robot-{rid}-alive", "ingress", ["liveliness_token"], [f"fb/{m}/alive/{rid}"])]


def _fleet_rules(m: str, fid: str, robots: Sequence[str]) -> list[dict[str, Any]]:
    return [_rule(f"fleet-{fid}", "ingress", ["put"], [f"fb/{m}/in/{r}/*" for r in robots]),
            _rule(f"fleet-{fid}-alive", "ingress", ["liveliness_token"], [f"fb/{m}/alive/{r}" for r in robots])]


def _source_rules(m: str, sid: str) -> list[dict[str, Any]]:
    return [_rule(f"source-{sid}", "ingress", ["put"], [f"fb/{m}/in/{sid}/proposal"]),
            _rule(f"source-{sid}-alive", "ingress", ["liveliness_token"], [f"fb/{m}/alive/{sid}"])]


def _router_rules(m: str) -> list[dict[str, Any]]:
    """The router as seen from the governor's own session: it forwards the robots' and sources' traffic (already
    filtered per identity on the router) and the governor's own to the others; it never writes the ledger."""
    ledger, rng, inputs, alive = f"fb/{m}/ledger", f"fb/{m}/ledger/range", f"fb/{m}/in/**", f"fb/{m}/alive/*"
    return [
        _rule("router-forward-in", "ingress", ["put"], [inputs]),
        _rule("router-forward-alive-in", "ingress", ["liveliness_token"], [alive]),
        _rule("router-forward-out", "egress", ["put"], [ledger]),
        _rule("router-serve-out", "egress", ["declare_queryable", "reply"], [rng]),
        _rule("router-query-in", "ingress", ["query"], [rng]),
        _rule("router-watch-out", "egress", ["declare_subscriber"], [inputs]),
        _rule("router-watch-alive-out", "egress", ["declare_liveliness_subscriber", "liveliness_query"], [alive]),
    ]


def access_control(m: str, participants: dict[str, str],
                   fleets: dict[str, Sequence[str]] | None = None) -> dict[str, Any]:
    """The `access_control` section (default deny) for mission chunk `m` and `participants` {id: role}; each
    participant of role fleet writes for the robots `fleets` gives it."""
    bad = {p: r for p, r in participants.items() if r not in ROLES}
    if bad:
        raise ValueError(f"unknown roles {bad} (roles: {', '.join(ROLES)})")
    fleets = fleets or {}
    unnamed = sorted(p for p, r in participants.items() if r == "fleet" and not fleets.get(p))
    if unnamed:
        raise ValueError(f"fleet {unnamed[0]!r} has no robots")
    rules = _everyone_rules(m) + _governor_rules(m) + _router_rules(m)
    everyone = sorted(participants)
    subjects = [{"id": "everyone", "cert_common_names": everyone}]
    policies = [{"rules": ["read-ledger-in", "read-ledger-out", "told-of-governor"], "subjects": ["everyone"]}]
    for pid, role in sorted(participants.items()):
        if role == "robot":
            own = _robot_rules(m, pid)
        elif role == "source":
            own = _source_rules(m, pid)
        elif role == "fleet":
            own = _fleet_rules(m, pid, sorted(fleets[pid]))
        else:
            own = []
        rules += own
        subjects.append({"id": f"id-{pid}", "cert_common_names": [pid]})
        names = [r["id"] for r in own] or _role_rule_ids(role, m)
        if names:
            policies.append({"rules": names, "subjects": [f"id-{pid}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def _role_rule_ids(role: str, m: str) -> list[str]:
    if role == "governor":
        return [r["id"] for r in _governor_rules(m)]
    if role == "router":
        return [r["id"] for r in _router_rules(m)]
    return []


# How soon a session whose link went tries to connect again: Zenoh's default waits 1 s, then 2 s, then 4 s
# between attempts, so a link cut for 1 s could stay down 3 s — past the governor's 2 s grace — and a robot whose
# Wi-Fi dropped for a second was declared lost. Measured through a toxic proxy: with this, a session is back
# within 0.5 s of its link healing, whatever the outage's length.
CONNECT_RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}


def participant_config(
    pid: str,
    *,
    ca: str | Path,
    cert: str | Path,
    key: str | Path,
    mode: str,
    connect: Iterable[str] = (),
    listen: Iterable[str] = (),
    acl: dict[str, Any] | None = None,
    lease_ms: int | None = None,
) -> dict[str, Any]:
    """One participant's Zenoh config as a dict (valid JSON, hence valid JSON5, for `zenoh.Config.from_file`)."""
    link: dict[str, Any] = {"tls": tls_section(ca, cert, key)}
    if lease_ms is not None:
        link["tx"] = {"lease": int(lease_ms)}
    config: dict[str, Any] = {
        "mode": mode,
        "connect": {"endpoints": list(connect), "retry": dict(CONNECT_RETRY)},
        "listen": {"endpoints": list(listen)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": link},
    }
    if acl is not None:
        config["access_control"] = acl
    return config
