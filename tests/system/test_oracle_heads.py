"""The recorded oracle heads (bench/oracle_heads.json) are what this tree produces, for a few cheap runs.

bench/oracle.py re-runs all 141 recorded missions; this test re-runs three of them in CI so a change of behaviour
that forgot to re-record the oracle (and to say which heads changed and why) fails here."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HEADS = json.loads((ROOT / "bench" / "oracle_heads.json").read_text())["runs"]


def _oracle():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("oracle", ROOT / "bench" / "oracle.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_oracle_covers_the_fixed_set_of_runs() -> None:
    keys = [_oracle().key(r) for r in _oracle().runs()]
    assert keys == list(HEADS), "bench/oracle_heads.json does not list exactly the oracle's runs"
    assert len(keys) == 141


@pytest.mark.timeout(120)
@pytest.mark.parametrize("run", ["factory:42:ours", "factory:43:dart-dag", "factory:44:noisy-agent"])
def test_a_recorded_mission_reproduces_its_head(run: str) -> None:
    scenario, seed, meth = run.split(":")
    got = _oracle().fingerprint((scenario, int(seed), meth))
    want = HEADS[run]
    assert (got["head_hash"], got["events"], got["audit_digest"]) == (
        want["head_hash"], want["events"], want["audit_digest"])
