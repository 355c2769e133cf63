"""Fixtures for the ledger tests: every store the store contract must hold for."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from ledger import LedgerStore, MCAPStore, MemoryStore


@pytest.fixture(params=["memory", "mcap"])
def store_kind(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture
def store(store_kind: str, tmp_path: Path) -> Iterator[LedgerStore]:
    s: LedgerStore = MemoryStore() if store_kind == "memory" else MCAPStore.create(tmp_path / "ledger.mcap")
    yield s
    s.close()
