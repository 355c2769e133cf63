"""`forestboard keys DIR SCENARIO`: make one mission's key directory (its layout: forestboard.app.keydir)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from forestboard.commands.flags import register_robots_flag, robots_flag


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    k = sub.add_parser(
        "keys",
        help="make a site CA, one certificate per participant, the governor's signing key and the bus configs",
        description=(
            "Make the keys of one mission in DIR: a site CA (DIR/ca.pem, DIR/ca.key), the governor's Ed25519 "
            "ledger-signing key, and one bundle DIR/<id>/ per participant (router, governor, each robot of "
            "SCENARIO, each --sources id) holding only what it needs: its certificate (common name = id; only "
            "the router's and the governor's name the --host names) and key, ca.pem, the governor's public key, "
            "its Zenoh config <id>.json5 (mutual TLS; the router's and governor's carry the access-control "
            "rules) and the manifest; only the governor's bundle holds the signing key. A --fleet gets one bundle "
            "DIR/<fleet>/ whose certificate writes for exactly its robots (run it with `peer --keys DIR/<fleet>`); "
            "its robots get no bundle of their own. Copy each bundle to its participant's host, anywhere, and run "
            "it with --keys DIR/<id>. Keep ca.key offline."
        ),
    )
    k.add_argument("dir", metavar="DIR", help="directory to write (refused if it exists and is not empty)")
    k.add_argument("scenario", metavar="SCENARIO", help="the mission's scenario")
    k.add_argument("--seed", type=int, default=42, help="scenario seed (default 42)")
    k.add_argument("--method", default=None, help="the mission's method (default: rules cover every method)")
    k.add_argument("--sources", default="", metavar="A,B,...", help="ids of external proposal sources")
    k.add_argument("--fleet", action="append", default=[], metavar="[NAME=]SET",
                   help="a fleet: robots SET (ids and ranges, e.g. r01-r06 or r01-r04,r09) run in one process "
                        "under one certificate NAME (default fleet<k> for the k-th --fleet); repeat per fleet")
    k.add_argument("--host", action="append", metavar="H",
                   help="a name or address participants are reached at (repeat; default localhost and 127.0.0.1)")
    k.add_argument("--port", type=int, default=7447, help="the router's port (default 7447)")
    register_robots_flag(k)
    k.add_argument("--force", action="store_true", help="replace the key files in an existing DIR")
    k.set_defaults(handler=_keys)


def _keys(args: argparse.Namespace) -> int:
    from forestboard.app.fleets import parse_fleet
    from forestboard.app.keydir import mission_manifest, write_keys
    from forestboard.errors import UserError

    sources = [s for s in (x.strip() for x in args.sources.split(",")) if s]
    fleets: dict[str, list[str]] = {}
    for k, text in enumerate(args.fleet, 1):
        name, robots = parse_fleet(text, k)
        if name in fleets:
            raise UserError(f"--fleet: {name!r} is given twice")
        fleets[name] = robots
    manifest = mission_manifest(args.scenario, args.seed, args.method, sources, args.host, args.port, fleets,
                                robots_flag(args, args.scenario))
    write_keys(Path(args.dir), manifest, force=args.force)
    print(f"keys for {len(manifest['participants'])} participants written to {args.dir}/<id>/ (mission "
          f"{manifest['mission']}); copy each bundle to its host; keep ca.key offline", file=sys.stderr)
    return 0
