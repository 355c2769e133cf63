"""`replay --keys` / `--pubkey` proves authorship offline from the ledger file: every event covered by a valid seal
of the governor's key, or exit 3 naming the first seq that is not (a ledger rewritten and re-chained by anyone
else, seals by another key, no seals at all). Without a key, replay says it did not check."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest

import synthetic
from forestboard.cli import main
from governor.service.journal import Journal
from ledger import Envelope, LedgerStore, MCAPStore, MemoryStore, PendingEvent, open_ledger
from ledger.trust import KeyDir, Seal, Signer
from replay.authorship import check_authorship

BATCH = 7


class _SealingStore:
    """A store that seals every batch right after appending it, as the governor does."""

    def __init__(self, store: LedgerStore, signer: Signer) -> None:
        self.store, self.signer = store, signer

    def append(self, events, expected_head):  # type: ignore[no-untyped-def]
        batch = self.store.append(events, expected_head)
        if batch:
            self.store.put_seal(self.signer.sign(batch[-1].seq, batch[-1].hash), self.signer.public_key)
        return batch

    def __getattr__(self, name: str) -> object:
        return getattr(self.store, name)


def _mission(store: LedgerStore, signer: Signer | None) -> Journal:
    """The synthetic mission of the replay tests, appended BATCH events at a time (sealed when `signer`)."""
    j = Journal(_SealingStore(store, signer) if signer else store, snapshot_every=50)  # type: ignore[arg-type]
    j.append([synthetic.declaration(nodes=40, robots=5, seed=1)], 0)
    pending: list[object] = []
    for e in synthetic.drive(j.state, seed=1):
        pending.append(e)
        if len(pending) == BATCH:
            j.append(pending, 1_000_000 * j.state.clock.epoch)  # type: ignore[arg-type]
            pending = []
    if pending:
        j.append(pending, 1_000_000 * j.state.clock.epoch)  # type: ignore[arg-type]
    return j


def _keydir(path: Path, signer: Signer) -> Path:
    path.mkdir()
    signer.save(path / KeyDir.SIGNING_KEY)
    signer.verifier().save(path / KeyDir.SIGNING_PUB)
    return path


@pytest.fixture(scope="module")
def governor() -> Signer:
    return Signer.generate()


@pytest.fixture
def signed(tmp_path: Path, governor: Signer) -> tuple[Path, Path, int]:
    """A ledger sealed after every batch, the governor's key directory, and the event count."""
    path = tmp_path / "signed.mcap"
    with MCAPStore.create(path) as store:
        j = _mission(store, governor)
    return path, _keydir(tmp_path / "keys", governor), j.state.version


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_a_ledger_sealed_after_each_batch_proves_its_authorship(signed, governor: Signer, capsys) -> None:
    path, keys, n = signed
    code, out, err = _run(capsys, "replay", str(path), "--keys", str(keys))
    assert code == 0 and err == ""
    assert f"authorship: every event 0..{n - 1} is signed by the governor key {governor.public_key[:16]}…" in out
    pub = keys / KeyDir.SIGNING_PUB
    code, out, _ = _run(capsys, "replay", str(path), "--pubkey", str(pub), "--json")
    got = json.loads(out)["authorship"]
    assert code == 0 and got["checked"] and got["proven"] and got["key"] == governor.public_key
    assert got["covered_through"] == n - 1 and got["first_uncovered"] is None and got["bad_seals"] == 0
    assert got["seals_checked"] == 1 + (n - 1 + BATCH - 1) // BATCH  # the declaration's batch, then BATCH each


def _rewrite(src: Path, dst: Path, change_seq: int) -> int:
    """Rewrite `src` as anyone could: one event changed, the chain re-sealed (every hash recomputed), the batches
    as they were, and the governor's old seals copied after them. Returns the changed event's batch start."""
    store, _ = open_ledger(src)
    with store:
        envs: list[Envelope] = list(store.read())
        seals = store.seals()
    ends = {seal.seq: (seal, key) for seal, key in seals}
    start = 0
    with MCAPStore.create(dst) as out:
        batch: list[PendingEvent] = []
        for env in envs:
            log_time = env.log_time + (1 if env.seq == change_seq else 0)
            batch.append(PendingEvent(env.kind, bytes(env.payload), log_time))
            if env.seq in ends:
                if env.seq - len(batch) < change_seq <= env.seq:
                    start = env.seq - len(batch) + 1
                out.append(batch, out.head().hash)
                out.put_seal(*ends[env.seq])
                batch = []
    return start


def test_a_ledger_rewritten_and_re_chained_offline_fails_at_the_first_changed_batch(signed, tmp_path: Path,
                                                                                    capsys) -> None:
    path, keys, n = signed
    forged = tmp_path / "forged.mcap"
    start = _rewrite(path, forged, change_seq=100)
    assert 0 < start <= 100
    code, out, err = _run(capsys, "replay", str(forged), "--keys", str(keys), "--json")
    got = json.loads(out)
    assert code == 3
    assert got["valid"] is True  # the chain itself is intact: only authorship fails
    assert got["authorship"]["first_uncovered"] == start and got["authorship"]["covered_through"] == start - 1
    assert got["authorship"]["bad_seals"] == (n - start + BATCH - 1) // BATCH
    assert err.count("\n") == 1 and f"seq {start} is not covered" in err
    assert "the ledger was changed after it was sealed" in err


def test_seals_by_another_key_cover_nothing(tmp_path: Path, governor: Signer, capsys) -> None:
    path = tmp_path / "other.mcap"
    intruder = Signer.generate()
    with MCAPStore.create(path) as store:
        _mission(store, intruder)
    keys = _keydir(tmp_path / "keys", governor)
    code, out, err = _run(capsys, "replay", str(path), "--keys", str(keys))
    assert code == 3
    assert "authorship: NOT proven from seq 0 on" in out
    assert err.count("\n") == 1 and "seq 0 is not covered" in err
    assert f"signed by key {intruder.public_key[:16]}…, not the trusted key {governor.public_key[:16]}…" in err
    code, out, _ = _run(capsys, "replay", str(path))
    assert code == 0 and f"the ledger holds " in out and f"seals by key {intruder.public_key[:16]}…" in out


def test_an_unsigned_ledger_is_not_checked_without_a_key_and_fails_at_seq_0_with_one(tmp_path: Path,
                                                                                     governor: Signer,
                                                                                     capsys) -> None:
    path = tmp_path / "plain.mcap"
    with MCAPStore.create(path) as store:
        _mission(store, None)
    code, out, err = _run(capsys, "replay", str(path))
    assert code == 0 and err == ""
    assert "authorship: not checked (no --keys/--pubkey given); the ledger holds no seals" in out
    code, out, _ = _run(capsys, "replay", str(path), "--json")
    assert code == 0 and json.loads(out)["authorship"] == {"checked": False, "seals": 0, "keys": []}
    keys = _keydir(tmp_path / "keys", governor)
    code, out, err = _run(capsys, "replay", str(path), "--keys", str(keys))
    assert code == 3 and err.count("\n") == 1
    assert "seq 0 is not covered" in err and "the ledger holds no seals" in err


def test_a_batch_appended_but_never_sealed_is_the_first_uncovered(tmp_path: Path, governor: Signer) -> None:
    store = MemoryStore()
    _mission(store, governor)
    last = store.head().count
    store.append([PendingEvent("epoch-ended", b"{}", 10**9)] * 2, store.head().hash)  # then a crash: no seal
    got = check_authorship(store, governor.verifier())
    assert (got.covered_through, got.first_uncovered, got.bad_seals) == (last - 1, last, 0)
    assert got.reason is not None and got.reason.endswith("no seal on it or after it")


def test_a_seal_does_not_cover_an_event_whose_hash_does_not_recompute(governor: Signer) -> None:
    store = MemoryStore()
    _mission(store, governor)
    envs = list(store.read())
    bad = msgspec.structs.replace(envs[20], log_time=envs[20].log_time + 1)  # recorded hash kept: a lie

    class Tampered(MemoryStore):
        def read(self, start: int = 0, stop: int | None = None):  # type: ignore[no-untyped-def]
            return iter([bad if e.seq == 20 else e for e in envs][start:stop])

    t = Tampered()
    t.seals = store.seals  # type: ignore[method-assign]
    t.head = store.head  # type: ignore[method-assign]
    got = check_authorship(t, governor.verifier())
    assert got.events == 20 and got.first_uncovered is not None and got.first_uncovered <= 20


def test_a_forged_signature_under_the_trusted_key_is_refused(governor: Signer) -> None:
    store = MemoryStore()
    _mission(store, governor)
    h = store.head()
    store.put_seal(Seal(seq=h.count - 1, hash=h.hash, sig="00" * 64), governor.public_key)
    got = check_authorship(store, governor.verifier())
    assert got.proven and got.bad_seals == 1  # the real seal covers; the forged one is counted, named
    assert got.first_bad_seal is not None and "not signed by the trusted key" in got.first_bad_seal


def test_a_ledger_written_before_seals_existed_is_not_covered(governor: Signer) -> None:
    path = Path(__file__).parent.parent / "ledger" / "data" / "pre-seal.mcap"
    with MCAPStore.open(path) as store:
        got = check_authorship(store, governor.verifier())
    assert (got.events, got.first_uncovered, got.seals_checked) == (7, 0, 0)


@pytest.mark.parametrize("case", ["no-dir", "empty-dir", "not-a-key", "both"])
def test_a_bad_key_is_one_line_and_exit_2(signed, tmp_path: Path, case: str, capsys) -> None:
    path, keys, _ = signed
    if case == "no-dir":
        argv = ["--keys", str(tmp_path / "nowhere")]
    elif case == "empty-dir":
        (tmp_path / "empty").mkdir()
        argv = ["--keys", str(tmp_path / "empty")]
    elif case == "not-a-key":
        junk = tmp_path / "junk.pub"
        junk.write_text("not a key\n")
        argv = ["--pubkey", str(junk)]
    else:
        argv = ["--keys", str(keys), "--pubkey", str(keys / KeyDir.SIGNING_PUB)]
    if case == "both":
        with pytest.raises(SystemExit) as exc:
            main(["replay", str(path), *argv])
        assert exc.value.code == 2
        return
    code, out, err = _run(capsys, "replay", str(path), *argv)
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert ("no such key directory" in err) == (case == "no-dir")


def test_replay_without_a_key_never_loads_the_signing_library(signed, tmp_path: Path) -> None:
    path, _, _ = signed
    code = ("import sys\nfrom forestboard.cli import main\n"
            f"assert main(['replay', {str(path)!r}]) == 0\n"
            "assert 'ledger.trust' not in sys.modules and 'cryptography' not in sys.modules\n")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}  # this tree, not an installed one
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "seals by key" in done.stdout


def test_the_help_documents_exit_3_for_authorship(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["replay", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--keys DIR" in out and "--pubkey FILE" in out and "authorship is not proven" in out
