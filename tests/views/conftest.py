"""A real mission ledger for the view tests: one lockstep factory mission, run once per session through the CLI."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ledger import open_ledger
from replay.views import MissionView, build_view


@pytest.fixture(scope="session")
def factory_ledger(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("views") / "factory.mcap"
    done = subprocess.run([sys.executable, "-m", "forestboard", "run", "factory", "--peers", "inproc", "--ledger",
                           str(path), "--quiet"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return path


@pytest.fixture(scope="session")
def factory_view(factory_ledger: Path) -> MissionView:
    store, _ = open_ledger(factory_ledger, "r")
    with store:
        return build_view(store.read())


@pytest.fixture(scope="session")
def factory_events(factory_ledger: Path) -> list[tuple[str, object]]:
    from governor.fold.ledger_fold import decode_envelope

    store, _ = open_ledger(factory_ledger, "r")
    with store:
        return [(env.kind, decode_envelope(env)) for env in store.read()]
