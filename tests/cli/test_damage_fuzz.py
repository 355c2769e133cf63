"""Every command that reads a ledger, over 50 truncations and 50 bit flips of a real, signed mission ledger: no
traceback, only the documented exit codes (0 intact, 2 bad input, 3 damaged), and exit 0 only with the answer
the undamaged ledger gives for the same version, so a clean answer is never given over a corrupt middle.

The ledger is the first events of a factory mission run in-process (re-journalled, with a snapshot every 100
events and a governor seal after every batch), so every record type is in it: batches, snapshots, seals, the
index and the summary. Commands run in-process through `main(argv)`; a few mutants also through a real process."""

from __future__ import annotations

import functools
import json
import random
import subprocess
import sys
from io import BytesIO
from itertools import groupby
from pathlib import Path
from typing import Any

import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

import replay.auditor.truth
from forestboard.cli import main
from forestboard.app.session import run_mission
from governor.service.journal import Journal
from governor.fold.ledger_fold import decode_envelope
from ledger import GENESIS_HASH, MCAPStore
from ledger.trust import Signer

ROOT = Path(__file__).resolve().parents[2]
EVENTS = 600
EXIT_CODES = {0, 2, 3}
N = 50


@pytest.fixture(scope="module")
def real_ledger(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    tmp = tmp_path_factory.mktemp("fuzz")
    run_mission("factory", 42, "ours", peers="inproc", ledger=tmp / "mission.mcap")
    with MCAPStore.open(tmp / "mission.mcap") as src:
        envs = list(src.read(0, EVENTS))
    signer = Signer.generate()
    path = tmp / "signed.mcap"
    with MCAPStore.create(path) as store:
        j = Journal(store, snapshot_every=100)
        for log_time, group in groupby(envs, key=lambda e: e.log_time):
            batch = j.append([decode_envelope(e) for e in group], log_time)
            store.put_seal(signer.sign(batch[-1].seq, batch[-1].hash), signer.public_key)
    assert j.head == envs[-1].hash  # re-journalling keeps every event's bytes
    hashes = [GENESIS_HASH, *(e.hash for e in envs)]
    pub = tmp / "governor.pub"
    signer.verifier().save(pub)
    node = next(n for n in j.state.board.tasks if j.state.board.tasks[n].owner)
    return {"path": path, "pub": pub, "node": node, "data": path.read_bytes(), "tmp": tmp, "hashes": hashes}


def commands(path: Path, pub: Path, node: str) -> list[list[str]]:
    p = str(path)
    return [
        ["replay", p, "--json"],
        ["replay", p, "--to", "300", "--json"],
        ["replay", p, "--pubkey", str(pub), "--json"],
        ["audit", p, "--json"],
        ["audit", p, "--at", "250", "--json"],
        ["audit", p, "--epoch", "5", "--json"],
        ["audit", p, "--at", "400", "--node", node, "--json"],
        ["audit", p, "--nodes", "--json"],
        ["audit", p, "--metrics", "--json"],
        ["diff", p, "120", "480", "--json"],
        ["info", p, "--json"],
    ]


@pytest.fixture(scope="module", autouse=True)
def _regenerate_truth_once() -> Any:
    """audit --metrics regenerates the factory scenario for every call; the generator is deterministic, so the
    fuzz generates it once (its speed is not what is tested here)."""
    mp = pytest.MonkeyPatch()
    mp.setattr(replay.auditor.truth, "generate", functools.lru_cache(maxsize=4)(replay.auditor.truth.generate))
    yield
    mp.undo()


def _run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _key(argv: list[str], out: dict[str, Any]) -> tuple[str, ...]:
    """The command with its version pinned to the one it answered for (a file cut at a record boundary reads as
    a ledger that was never closed: its head is earlier, and the answer must be the original's at that head)."""
    if argv[0] == "replay" or ("audit" == argv[0] and "--at" not in argv and "--epoch" not in argv):
        return (*argv[:1], *argv[2:], f"@{out.get('version', out.get('events'))}")
    return (*argv[:1], *argv[2:])


def _expected(capsys: pytest.CaptureFixture[str], real: dict[str, Any], argv: list[str], out: dict[str, Any],
              cache: dict[tuple[str, ...], Any]) -> Any:
    """The undamaged ledger's answer to the same question, at the same version."""
    key = _key(argv, out)
    if key not in cache:
        orig = [argv[0], str(real["path"]), *argv[2:]]
        pinned = key[-1][1:] if key[-1].startswith("@") else None
        if pinned is not None and argv[0] == "audit":
            orig = [*orig, "--at", pinned]
        elif pinned is not None and argv[0] == "replay" and "--to" not in argv:
            orig = [*orig, "--to", pinned]
        code, text, _ = _run(capsys, orig)
        cache[key] = (code, json.loads(text) if text.strip() else None)
    return cache[key]


def _comparable(argv: list[str], out: dict[str, Any]) -> Any:
    if argv[0] == "replay":
        return {k: out[k] for k in ("version", "head_hash", "state_digest")}
    return out


def _mutants(data: bytes) -> list[tuple[str, bytes]]:
    rng = random.Random(12)
    size = len(data)
    cuts = sorted({8, 40, size - 1, size - 8, *(rng.randrange(9, size - 1) for _ in range(N - 4))})
    while len(cuts) < N:
        cuts = sorted({*cuts, rng.randrange(9, size - 1)})
    out = [(f"cut@{c}", data[:c]) for c in cuts]
    for _ in range(N):
        pos, bit = rng.randrange(size), rng.randrange(8)
        flipped = bytearray(data)
        flipped[pos] ^= 1 << bit
        out.append((f"flip@{pos}.{bit}", bytes(flipped)))
    return out


def test_every_reading_command_is_honest_about_every_mutant(real_ledger: dict[str, Any], capsys) -> None:
    real, cache = real_ledger, {}
    mutant = real["tmp"] / "mutant.mcap"
    seen: dict[int, int] = {0: 0, 2: 0, 3: 0}
    for name, data in _mutants(real["data"]):
        mutant.write_bytes(data)
        for argv in commands(mutant, real["pub"], real["node"]):
            code, text, err = _run(capsys, argv)
            where = f"{name}: {' '.join(argv[:1] + argv[2:])}"
            assert code in EXIT_CODES, where
            assert "Traceback" not in err, where
            seen[code] += 1
            if code != 0:
                assert err.strip(), where
                continue
            got = json.loads(text)
            if argv[0] == "info":  # the summary of the chain it verified: a prefix of the original's
                assert got["chain"]["intact"] and got["head_hash"] == real["hashes"][got["events"]], where
                continue
            want_code, want = _expected(capsys, real, argv, got, cache)
            assert want_code == 0 and _comparable(argv, got) == _comparable(argv, want), where
    assert seen[3] > 0 and seen[0] > 0  # both damaged and harmless mutants were met


@pytest.mark.parametrize("case", ["cut", "flip"])
def test_in_a_real_process_a_damaged_ledger_is_one_line_and_exit_3(real_ledger: dict[str, Any], case: str) -> None:
    data = bytearray(real_ledger["data"])
    if case == "cut":
        data = data[: len(data) // 2]
    else:
        at = _chunk_holding(bytes(data), 200)
        data[at] ^= 0x01
    path = real_ledger["tmp"] / f"{case}.mcap"
    path.write_bytes(bytes(data))
    for argv in (["audit", str(path)], ["diff", str(path), "0", "500"], ["info", str(path)]):
        proc = subprocess.run([sys.executable, "-m", "forestboard", *argv], capture_output=True, text=True,
                              timeout=120, cwd=real_ledger["tmp"], env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
        assert proc.returncode == 3, (argv, proc.stderr)
        assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
        assert "ledger damaged at seq" in proc.stderr


def _chunk_holding(data: bytes, seq: int) -> int:
    """A byte in the middle of the (compressed) body of the ledger chunk that holds event ``seq``."""
    with BytesIO(data) as f:
        for rec in StreamReader(f, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                (msg,) = [m for m in breakup_chunk(rec) if isinstance(m, Message)]
                if msg.channel_id == 1 and any(e["seq"] == seq for e in json.loads(msg.data)["events"]):
                    return f.tell() - len(rec.data) // 2  # the body is the chunk record's last field
    raise AssertionError(f"no chunk holds seq {seq}")


def test_export_and_render_are_honest_about_every_mutant(real_ledger: dict[str, Any], capsys) -> None:
    """The view commands over the same 50 cuts and 50 flips: never a traceback, only the documented exit codes,
    and a file written (exit 0) only when the chain the view used is intact — the mutant then replays cleanly."""
    tmp = real_ledger["tmp"]
    mutant, png, fox = tmp / "vmutant.mcap", tmp / "view.png", tmp / "view-fox.mcap"
    seen: dict[int, int] = {0: 0, 2: 0, 3: 0}
    for name, data in _mutants(real_ledger["data"]):
        mutant.write_bytes(data)
        for argv, out in ((["render", str(mutant), "--png", str(png)], png),
                          (["export", str(mutant), "--foxglove", str(fox)], fox)):
            out.unlink(missing_ok=True)
            code, _text, err = _run(capsys, argv)
            where = f"{name}: {argv[0]}"
            assert code in EXIT_CODES and "Traceback" not in err, where
            seen[code] += 1
            if code == 0:
                assert out.is_file() and out.stat().st_size > 0, where
                replayed, _o, _e = _run(capsys, ["replay", str(mutant), "--json"])
                assert replayed == 0, f"{where}: a view was written over a ledger replay calls damaged"
            else:
                assert err.strip(), where
    assert seen[3] > 0 and seen[0] > 0
