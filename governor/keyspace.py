"""The Zenoh key space (docs/design.md, Key space), built in one place. `<m>` is the mission id, `<peer>` a participant id.

| key                          | writer                | what                                              |
| fb/<m>/ledger                | governor only         | committed events, one batch per publication       |
| fb/<m>/ledger/range          | governor (queryable)  | events from..to for catch-up                       |
| fb/<m>/in/<peer>/feedback    | that peer             | its epoch report (feedback + bids)                 |
| fb/<m>/in/<peer>/proposal    | that peer or source   | extra typed proposals                              |
| fb/<m>/alive/<peer>          | that peer             | liveliness token                                   |
| fb/<m>/play/<kind>           | `forestboard play`    | a recorded mission republished, one event a message |

The play keys are read-only for the mission: no governor, peer or source subscribes to them, so a recording
played while a mission of the same id runs cannot reach it.

Identity is the `<peer>` chunk of the key a message arrived on, never anything inside the payload. "That peer"
includes the fleet process hosting a robot (peers/robot/fleet.py): it writes each of its robots' keys, and access
control (peers/bus/acl.py) lets it write those and no other."""

from __future__ import annotations

import re

from governor.errors import InvalidKey

_ID = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")
CHANNELS = ("feedback", "proposal")


def valid_id(name: str) -> bool:
    """Mission and peer ids are 1–64 characters of letters, digits, '_' and '-' (no key-expression syntax)."""
    return bool(_ID.match(name))


def _check(name: str, what: str) -> str:
    if not valid_id(name):
        raise InvalidKey(f"{what} id", name, "use 1-64 letters, digits, '_' or '-'")
    return name


def ledger_key(mission: str) -> str:
    return f"fb/{_check(mission, 'mission')}/ledger"


def range_key(mission: str) -> str:
    return f"fb/{_check(mission, 'mission')}/ledger/range"


def inbound_key(mission: str, peer: str, channel: str) -> str:
    if channel not in CHANNELS:
        raise InvalidKey("channel", channel, f"one of {', '.join(CHANNELS)}")
    return f"fb/{_check(mission, 'mission')}/in/{_check(peer, 'peer')}/{channel}"


def inbound_expr(mission: str) -> str:
    return f"fb/{_check(mission, 'mission')}/in/*/*"


def alive_key(mission: str, peer: str) -> str:
    return f"fb/{_check(mission, 'mission')}/alive/{_check(peer, 'peer')}"


def alive_expr(mission: str) -> str:
    return f"fb/{_check(mission, 'mission')}/alive/*"


def play_key(mission: str, kind: str) -> str:
    return f"fb/{_check(mission, 'mission')}/play/{_check(kind, 'event kind')}"


def play_expr(mission: str) -> str:
    return f"fb/{_check(mission, 'mission')}/play/*"


def parse_inbound(mission: str, key: str) -> tuple[str, str] | None:
    """(peer, channel) of an inbound key of this mission, or None if the key is not one."""
    parts = key.split("/")
    if len(parts) != 5 or parts[0] != "fb" or parts[1] != mission or parts[2] != "in":
        return None
    peer, channel = parts[3], parts[4]
    if not valid_id(peer) or channel not in CHANNELS:
        return None
    return peer, channel


def parse_alive(mission: str, key: str) -> str | None:
    parts = key.split("/")
    if len(parts) != 4 or parts[0] != "fb" or parts[1] != mission or parts[2] != "alive" or not valid_id(parts[3]):
        return None
    return parts[3]
