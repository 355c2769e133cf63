from __future__ import annotations

from pathlib import Path

import pytest

from governor.service.journal import Journal
from ledger import MCAPStore, MemoryStore
from replay_support import write_mission


@pytest.fixture
def ledger_file(tmp_path: Path) -> tuple[Path, Journal]:
    path = tmp_path / "mission.mcap"
    with MCAPStore.create(path) as store:
        j = write_mission(store)
    return path, j


@pytest.fixture
def memory_mission() -> Journal:
    return write_mission(MemoryStore())
