"""`forestboard audit`: the state, its derived ECT and one node's provenance at a version."""

from __future__ import annotations

import json

import pytest

from forestboard.cli import main


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_audit_prints_state_ect_and_provenance(ledger_file, capsys) -> None:
    path, journal = ledger_file
    node = sorted(n for n, t in journal.state.board.tasks.items() if t.proposal is not None or t.progress)[0]
    code, out, _ = _run(capsys, "audit", str(path), "--at", "200", "--node", node, "--json")
    got = json.loads(out)
    assert code == 0 and got["version"] == 200 and len(got["state_digest"]) == 64
    assert sum(got["nodes"].values()) == 40
    assert set(got["ect"]["edges"]) == {"pre", "flow", "mutex", "sync", "spatial", "soft"}
    assert got["node"]["history"][0]["kind"] == "mission-declared"
    code, out, _ = _run(capsys, "audit", str(path))
    assert code == 0 and "robot" in out and "ect" in out
