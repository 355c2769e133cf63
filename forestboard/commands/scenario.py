"""`forestboard scenario NAME`: generate a benchmark scenario and show its Table-2 counts, as a table, as JSON, or
as a map drawn to a PNG (forestboard.view.scenario_map)."""

from __future__ import annotations

import argparse
import sys
import json
import os
from pathlib import Path
from typing import Any

from forestboard.commands.flags import register_robots_flag, robots_flag
from forestboard.errors import UserError
from sim2d import NAMES, Sim2dError, counts, generate


def register(subparsers: Any) -> None:
    """Add the `scenario` subcommand."""
    p = subparsers.add_parser("scenario", help="generate a benchmark scenario and print its counts")
    p.add_argument("name", help=f"one of: {', '.join(NAMES)}")
    p.add_argument("--seed", type=int, default=42, help="non-negative integer seed (default 42)")
    p.add_argument("--stress", type=float, default=0.0, help="disturbance/contention knob in [0, 1] (default 0)")
    register_robots_flag(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--png", metavar="FILE", help="draw the map to FILE (a .png name in an existing folder)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Generate, then print counts and optionally draw the map."""
    if args.name not in NAMES:
        raise UserError(f"unknown scenario {args.name!r}; valid names: {', '.join(NAMES)}")
    if args.seed < 0:
        raise UserError(f"--seed must be a non-negative integer, got {args.seed}")
    robots = robots_flag(args, args.name)
    if args.png:
        check_png_path(args.png)
    try:
        scn = generate(args.name, args.seed, args.stress, robots)
    except Sim2dError as err:
        raise UserError(str(err)) from None
    c = counts(scn)
    row: dict[str, Any] = {
        "scenario": c.scenario,
        "seed": c.seed,
        "robots": c.robots,
        "robot_ids": list(c.robot_ids),
        "executable_nodes": c.executable_nodes,
        "unknown_fraction": round(c.unknown_fraction, 4),
        "trees": c.trees,
        "cross_tree_dependencies": c.cross_tree_dependencies,
        "resources": c.resources,
        "faults": c.faults,
    }
    if args.json:
        print(json.dumps(row))
    else:
        print(f"scenario {c.scenario}  seed {c.seed}  stress {args.stress:g}")
        for label, value in (
            ("robots", c.robots),
            ("executable nodes", c.executable_nodes),
            ("unknown share", f"{c.unknown_fraction:.1%} ({c.unknown_nodes} nodes)"),
            ("trees", c.trees),
            ("cross-tree dependencies", c.cross_tree_dependencies),
            ("resources (non-shareable)", c.resources),
            ("scheduled faults", c.faults),
        ):
            print(f"  {label:<27}{value}")
    if args.png:
        from forestboard.view.scenario_map import draw  # matplotlib, loaded only when a map is asked for

        draw(scn, args.png)
        print(f"wrote {args.png}: the map of {args.name} (seed {args.seed})", file=sys.stderr)
    return 0


def check_png_path(path: str) -> None:
    """A path a PNG can be written to, checked before any work: a .png file name in an existing folder."""
    target = Path(path)
    if target.is_dir():
        raise UserError(f"--png {path}: is a folder; give a file name such as {target / 'map.png'}")
    if target.suffix.lower() != ".png":
        raise UserError(f"--png {path}: the file name must end in .png")
    folder = target.parent
    if not folder.is_dir():
        raise UserError(f"--png {path}: no such folder {str(folder)!r}")
    if not os.access(folder, os.W_OK):
        raise UserError(f"--png {path}: folder {str(folder)!r} is not writable")

