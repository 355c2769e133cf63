"""`forestboard export`/`render`/`view` at the edges: outputs checked up front (one line, exit 2), a damaged
ledger drawn or exported up to its damage with a warning and exit 3 (never a traceback, never a picture past the
damage; `view` refuses it in one line), a version below the damage drawn with exit 0, and every flag has help."""

from __future__ import annotations

import argparse
import contextlib
import io
import subprocess
import traceback
from io import BytesIO
from pathlib import Path

import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from forestboard.cli import build_parser, main
from ledger import open_ledger

pytestmark = pytest.mark.timeout(120)


def fb(*args: str) -> subprocess.CompletedProcess[str]:
    """Run one command in this process (as `forestboard ARGS` would), capturing its exit code and output."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse's own errors
            code = int(exc.code or 0)
        except Exception:  # a traceback is what these tests rule out: show it as one
            traceback.print_exc(file=err)
            code = -1
    return subprocess.CompletedProcess(["forestboard", *args], code, out.getvalue(), err.getvalue())


def _one_line(done: subprocess.CompletedProcess[str], code: int) -> str:
    assert done.returncode == code, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, done.stderr
    return lines[0]


@pytest.mark.parametrize("cmd, flag, bad, why", [
    ("render", "--png", "{tmp}/missing/x.png", "does not exist"),
    ("render", "--png", "{tmp}/x.txt", "must end in .png"),
    ("render", "--png", "{tmp}", "is a folder"),
    ("export", "--foxglove", "{tmp}/x.png", "must end in .mcap"),
    ("export", "--foxglove", "{tmp}/nope/x.mcap", "does not exist"),
    ("export", "--foxglove", "{ledger}", "is the ledger itself"),
])
def test_bad_outputs_are_one_line_and_exit_2(factory_ledger: Path, tmp_path: Path, cmd: str, flag: str, bad: str,
                                              why: str) -> None:
    out = bad.format(tmp=tmp_path, ledger=factory_ledger)
    assert why in _one_line(fb(cmd, str(factory_ledger), flag, out), 2)
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "x.txt").exists()


def test_a_gif_with_a_wrong_name_is_refused_before_drawing(factory_ledger: Path, tmp_path: Path) -> None:
    done = fb("render", str(factory_ledger), "--png", str(tmp_path / "a.png"), "--gif", str(tmp_path / "a.png"))
    assert "must end in .gif" in _one_line(done, 2)
    assert not (tmp_path / "a.png").exists()


def test_versions_and_epochs_out_of_range_are_exit_2(factory_ledger: Path, tmp_path: Path) -> None:
    png = str(tmp_path / "a.png")
    assert "out of range" in _one_line(fb("render", str(factory_ledger), "--png", png, "--at", "10000000"), 2)
    assert "does not end" in _one_line(fb("render", str(factory_ledger), "--png", png, "--epoch", "100000"), 2)


def _ledger_chunk_after(data: bytes, offset: int) -> int:
    """A byte in the middle of the body of the first ledger-channel chunk after ``offset``."""
    with BytesIO(data) as f:
        for rec in StreamReader(f, emit_chunks=True).records:
            if isinstance(rec, Chunk) and f.tell() > offset:
                if any(isinstance(m, Message) and m.channel_id == 1 for m in breakup_chunk(rec)):
                    return f.tell() - len(rec.data) // 2  # the body is the chunk record's last field
    raise AssertionError("no ledger chunk after the offset")


def _damaged_copies(ledger: Path, tmp_path: Path) -> dict[str, Path]:
    data = ledger.read_bytes()
    store, _ = open_ledger(ledger, "r")
    with store:
        count = store.head().count
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    flipped = bytearray(data)
    at = _ledger_chunk_after(data, len(data) // 3)
    flipped[at] ^= 0x04  # a bit inside a batch's compressed events: the chunk's CRC and the chain tell
    flip = tmp_path / "flip.mcap"
    flip.write_bytes(bytes(flipped))
    assert count > 100
    return {"cut": cut, "flip": flip}


def test_a_damaged_ledger_is_drawn_up_to_its_damage_with_a_warning_and_exit_3(factory_ledger: Path,
                                                                               tmp_path: Path) -> None:
    """render and export answer for the intact prefix (never past the damage), say so, and exit 3; view, which
    would serve the mission as if whole, is one line and exit 3."""
    for name, bad in _damaged_copies(factory_ledger, tmp_path).items():
        store, rec = open_ledger(bad, "r")
        store.close()
        assert rec.first_bad_seq is not None and rec.intact_events > 1
        for args, out in ((("export", str(bad), "--foxglove", str(tmp_path / f"{name}.view.mcap")), f"{name}.view.mcap"),
                          (("render", str(bad), "--png", str(tmp_path / f"{name}.png")), f"{name}.png")):
            done = fb(*args)
            assert done.returncode == 3 and "Traceback" not in done.stderr, done.stderr
            warning, = done.stderr.strip().splitlines()
            assert warning.startswith("warning: ") and f"damaged at seq {rec.first_bad_seq}" in warning
            assert f"versions 0..{rec.intact_events}, the intact prefix" in warning
            assert f"version {rec.intact_events}" in done.stdout, done.stdout
            assert (tmp_path / out).stat().st_size > 1000
        line = _one_line(fb("view", str(bad), "--port", "0"), 3)
        assert "damaged" in line, (name, line)


def test_a_ledger_damaged_in_its_declaration_draws_nothing(factory_ledger: Path, tmp_path: Path) -> None:
    cut = tmp_path / "decl.mcap"
    cut.write_bytes(factory_ledger.read_bytes()[:40_000])  # inside the first append, the mission declaration
    for args in (("export", str(cut), "--foxglove", str(tmp_path / "decl.view.mcap")),
                 ("render", str(cut), "--png", str(tmp_path / "decl.png")),
                 ("audit", str(cut), "--metrics")):
        assert "0 events intact" in _one_line(fb(*args), 3)
    assert not (tmp_path / "decl.png").exists() and not (tmp_path / "decl.view.mcap").exists()


def test_a_version_before_the_damage_is_drawn_with_a_warning(factory_ledger: Path, tmp_path: Path) -> None:
    cut = _damaged_copies(factory_ledger, tmp_path)["cut"]
    done = fb("render", str(cut), "--png", str(tmp_path / "early.png"), "--at", "50")
    assert done.returncode == 0, done.stderr
    assert "damaged" in done.stderr and "before the damage" in done.stderr
    assert (tmp_path / "early.png").stat().st_size > 10_000


def test_every_flag_has_help() -> None:
    parser = build_parser(("forestboard.commands.view",))
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name in ("view", "export", "render"):
        for action in sub.choices[name]._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help"
