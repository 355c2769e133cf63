"""`forestboard info`, `--version`, `audit --epoch/--nodes`, `diff`'s text and `scenario --png`'s path checks."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import synthetic
from forestboard.cli import main
from governor.service.journal import Journal
from ledger import MCAPStore
from ledger.trust import Signer

ROOT = Path(__file__).resolve().parents[2]


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def signed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Journal, Signer]:
    path = tmp_path_factory.mktemp("info") / "signed.mcap"
    signer = Signer.generate()
    with MCAPStore.create(path) as store:
        j = Journal(store, snapshot_every=50)
        j.append([synthetic.declaration(nodes=20, robots=3, seed=4)], 0)
        for e in synthetic.drive(j.state, seed=4, max_events=300):
            batch = j.append([e], 1_000_000 * j.state.clock.epoch)
            store.put_seal(signer.sign(batch[-1].seq, batch[-1].hash), signer.public_key)
    return path, j, signer


def test_info_answers_what_ros2_bag_info_answers(signed, capsys) -> None:
    path, j, signer = signed
    code, out, err = _run(capsys, "info", str(path), "--json")
    got = json.loads(out)
    assert code == 0 and err == ""
    assert got["events"] == j.state.version and got["head_hash"] == j.head
    assert got["mission"]["seed"] == j.state.mission.seed and got["epochs"] == j.state.books.epochs
    assert sum(got["events_per_kind"].values()) == got["events"] and got["events_per_kind"]["mission-declared"] == 1
    assert got["robots"] == sorted(j.state.board.robots) and got["nodes"] == len(j.state.forest.nodes)
    assert got["snapshots"]["count"] == len(got["snapshots"]["versions"]) > 0
    assert got["size_bytes"] == path.stat().st_size
    seals = j.state.version - 1  # one after each batch but the declaration's
    assert got["signed_by"] == {"checked": False, "seals": seals, "keys": {signer.public_key: seals}}
    assert got["chain"] == {"intact": True, "first_bad_seq": None, "reason": None, "note": None}
    assert (got["mission"]["stress"], got["mission"]["hazards"]) == (0.0, "declared")
    code, out, _ = _run(capsys, "info", str(path))
    assert "conditions: stress 0, hazards declared" in out
    assert code == 0 and "signed by:" in out and signer.public_key[:16] in out and "chain:      intact" in out


def test_info_shows_the_declared_stress_and_hazard_mode(tmp_path: Path, capsys) -> None:
    import msgspec

    path = tmp_path / "stressed.mcap"
    decl = msgspec.structs.replace(synthetic.declaration(nodes=5, robots=2, seed=1), stress=0.5, hazards="sensed")
    with MCAPStore.create(path) as store:
        Journal(store).append([decl], 0)
    code, out, _ = _run(capsys, "info", str(path), "--json")
    assert code == 0 and (json.loads(out)["mission"]["stress"], json.loads(out)["mission"]["hazards"]) == (0.5, "sensed")
    assert "conditions: stress 0.5, hazards sensed" in _run(capsys, "info", str(path))[1]


def test_info_on_a_damaged_ledger_summarises_the_intact_prefix_and_exits_3(signed, tmp_path: Path, capsys) -> None:
    path, _, _ = signed
    data = bytearray(path.read_bytes())
    at = data.index(b'"seq":150,')
    data[at + 30] ^= 0x02
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    code, out, err = _run(capsys, "info", str(bad), "--json")
    got = json.loads(out)
    assert code == 3 and got["chain"]["intact"] is False and got["events"] == got["chain"]["first_bad_seq"] <= 150
    assert err.count("\n") == 1 and f"damaged at seq {got['events']}" in err


def test_version_matches_the_package_and_starts_without_the_command_modules() -> None:
    want = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    probe = ("import sys\nfrom forestboard.cli import main\ntry:\n    main(['--version'])\nexcept SystemExit:\n    pass\n"
             "print(sorted(m for m in sys.modules if m.startswith(('forestboard.commands.', 'sim2d', 'governor'))))\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, cwd=ROOT,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert out.stdout.splitlines() == [f"forestboard {want}", "[]"], out.stderr


def test_audit_by_epoch_lists_nodes_and_agrees_with_at(signed, capsys) -> None:
    path, j, _ = signed
    code, out, _ = _run(capsys, "audit", str(path), "--epoch", "2", "--nodes", "--json")
    got = json.loads(out)
    assert code == 0 and got["epoch"] == 2 and set(got["node_list"]) == set(j.state.forest.nodes)
    _, again, _ = _run(capsys, "audit", str(path), "--at", str(got["version"]), "--nodes", "--json")
    assert json.loads(again) == got
    code, _, err = _run(capsys, "audit", str(path), "--epoch", "999")
    assert code == 2 and "epoch 999 never ended" in err
    code, _, err = _run(capsys, "audit", str(path), "--node", "no-such-node")
    assert code == 2 and "--nodes" in err


def test_diff_prints_readable_lines_not_python_reprs(signed, capsys) -> None:
    path, _, _ = signed
    code, out, _ = _run(capsys, "diff", str(path), "20", "120")
    assert code == 0 and out.startswith("versions 20 -> 120\n")
    assert "{'" not in out and "('" not in out and "added" in out


@pytest.mark.parametrize("png, why", [("{tmp}", "is a folder"), ("{tmp}/map.txt", "must end in .png"),
                                      ("{tmp}/missing/map.png", "no such folder")])
def test_scenario_png_paths_are_checked_up_front(png: str, why: str, tmp_path: Path, capsys) -> None:
    code, out, err = _run(capsys, "scenario", "factory", "--png", png.format(tmp=tmp_path))
    assert code == 2 and out == "" and why in err and err.count("\n") == 1
    assert list(tmp_path.parent.glob(f"{tmp_path.name}.png")) == []
