"""Start-up of the read-only commands: `forestboard replay` and `audit` import what reading a ledger needs and
nothing of the scenario generators, scipy or the peers; every command module registers exactly the commands the
CLI's table sends to it."""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

import synthetic
from forestboard.cli import COMMAND_MODULES, COMMANDS
from governor.service.journal import Journal
from ledger import MCAPStore

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("scipy", "sim2d", "peers", "pymunk", "zenoh", "replay.auditor.auditor")


def test_each_command_module_registers_exactly_its_commands() -> None:
    for module in COMMAND_MODULES:
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(module).register(sub)
        assert set(sub.choices) == {c for c, m in COMMANDS.items() if m == module}


@pytest.fixture(scope="module")
def tiny_ledger(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("startup") / "tiny.mcap"
    with MCAPStore.create(path) as store:
        j = Journal(store, snapshot_every=50)
        j.append([synthetic.declaration(nodes=12, robots=2, seed=2)], 0)
        for e in synthetic.drive(j.state, seed=2, max_events=200):
            j.append([e], 0)
    return path


@pytest.mark.parametrize("command", [["replay"], ["audit"], ["audit", "--json"], ["info"], ["audit", "--nodes"]])
def test_a_read_only_command_imports_no_generator_solver_or_peer(tiny_ledger: Path, command: list[str]) -> None:
    probe = (
        "import contextlib, io, json, sys\n"
        "from forestboard.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    code = main({[*command, str(tiny_ledger)]!r})\n"
        f"heavy = sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r} or m in {HEAVY!r})\n"
        "print(json.dumps({'code': code, 'heavy': heavy}))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, cwd=ROOT,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result == {"code": 0, "heavy": []}
