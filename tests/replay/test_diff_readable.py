"""`forestboard diff` shows only what changed: no robot line without a change it can show, a node's children
(and a trace, preds, an owner) as what was added and removed rather than the whole list twice, and no
"rejected" for a node that is committed, running or completed through a commit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.cli import main
from ledger import open_ledger
from replay.rebuild import rebuild


@pytest.fixture(scope="module")
def ledger(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("diff") / "medium.mcap"
    assert main(["run", "medium", "--peers", "inproc", "--ledger", str(path), "--quiet", "--json"]) == 0
    return path


def _diff(capsys: pytest.CaptureFixture[str], ledger: Path, *extra: str) -> str:
    capsys.readouterr()
    assert main(["diff", str(ledger), "2000", "2600", *extra]) == 0
    out: str = capsys.readouterr().out
    return out


@pytest.mark.timeout(300)
def test_every_changed_line_says_what_changed(capsys: pytest.CaptureFixture[str], ledger: Path) -> None:
    text = _diff(capsys, ledger)
    changed = [ln for ln in text.splitlines() if ln.startswith("  ~ ")]
    assert changed and all(ln.split(": ", 1)[1].strip() for ln in changed if ": " in ln)
    assert not [ln for ln in changed if ln.rstrip().endswith(":")]
    out = json.loads(_diff(capsys, ledger, "--json"))
    for group, change in out.items():
        if isinstance(change, dict) and "changed" in change:
            assert all(old != new for old, new in change["changed"].values()), group
            header = f"{group}: {len(change['added'])} added, {len(change['removed'])} removed, " \
                     f"{len(change['changed'])} changed"
            assert header in text


@pytest.mark.timeout(300)
def test_children_change_as_added_and_removed(capsys: pytest.CaptureFixture[str], ledger: Path) -> None:
    out = json.loads(_diff(capsys, ledger, "--json"))
    grew = {k: (old, new) for k, (old, new) in out["nodes"]["changed"].items() if old["children"] != new["children"]}
    assert grew  # the mission inserted nodes between these versions
    text = _diff(capsys, ledger)
    for node, (old, new) in grew.items():
        line = next(ln for ln in text.splitlines() if ln.startswith(f"  ~ {node}: "))
        assert "children [" not in line
        for child in set(new["children"]) - set(old["children"]):
            assert f"+{child}" in line


@pytest.mark.timeout(300)
def test_a_committed_node_is_never_shown_rejected(capsys: pytest.CaptureFixture[str], ledger: Path) -> None:
    store, _ = open_ledger(ledger, "r")
    with store:
        state = rebuild(store, 2600).state
    out = json.loads(_diff(capsys, ledger, "--json"))
    ver = out["verifications"]
    shown = {**ver["added"], **{k: new for k, (_, new) in ver["changed"].items()}}
    held = {k for k in shown if state.forest.nodes[k].state.value in ("committed", "running", "completed")}
    assert held
    for k in held:
        assert "rejected" not in shown[k]["verdict"], (k, shown[k])
        assert shown[k]["proposal"] == state.board.tasks[k].proposal
