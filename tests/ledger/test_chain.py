"""The hash chain catches every change to a sealed event, and says where."""

from __future__ import annotations

import hashlib

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ledger import GENESIS_HASH, Envelope, InvalidEvent, MemoryStore, canonical_bytes, seal, verify_chain
from ledger_samples import events


def _chain(n: int) -> list[Envelope]:
    store = MemoryStore()
    store.append(events(0, n), GENESIS_HASH)
    return list(store.read())


def test_the_hash_is_sha256_of_the_previous_hash_and_the_documented_canonical_bytes() -> None:
    env = seal(0, "task.assigned", 7, b'{"node":"n1"}', GENESIS_HASH)
    body = b'{"seq":0,"kind":"task.assigned","log_time":7,"payload":{"node":"n1"}}'
    assert canonical_bytes(0, "task.assigned", 7, msgspec.Raw(b'{"node":"n1"}')) == body
    assert env.hash == hashlib.sha256(bytes(32) + body).hexdigest()
    assert env.prev_hash == GENESIS_HASH and env.seq == 0


def test_an_intact_chain_verifies_from_genesis_and_from_the_middle() -> None:
    chain = _chain(6)
    assert verify_chain(chain).ok
    tail = verify_chain(chain[3:], start_hash=chain[2].hash, start_seq=3)
    assert tail.ok and tail.valid_count == 3 and tail.head_hash == chain[-1].hash
    assert not verify_chain(chain[3:], start_hash=chain[1].hash, start_seq=3).ok


MUTATIONS = {
    "seq": lambda e: msgspec.structs.replace(e, seq=e.seq + 1),
    "kind": lambda e: msgspec.structs.replace(e, kind=e.kind + "x"),
    "log_time": lambda e: msgspec.structs.replace(e, log_time=e.log_time + 1),
    "payload": lambda e: msgspec.structs.replace(e, payload=msgspec.Raw(bytes(e.payload).replace(b"n", b"m", 1))),
    "prev_hash": lambda e: msgspec.structs.replace(e, prev_hash="1" * 64),
    "hash": lambda e: msgspec.structs.replace(e, hash="f" * 64),
}


@given(st.integers(min_value=0, max_value=5), st.sampled_from(sorted(MUTATIONS)))
def test_any_change_to_any_field_is_caught_at_that_seq(at: int, field: str) -> None:
    chain = _chain(6)
    chain[at] = MUTATIONS[field](chain[at])
    check = verify_chain(chain)
    assert not check.ok and check.first_bad_seq == at and check.valid_count == at
    assert check.head_hash == (chain[at - 1].hash if at else GENESIS_HASH)


def test_a_dropped_or_reordered_event_is_caught() -> None:
    chain = _chain(5)
    assert verify_chain(chain[:2] + chain[3:]).first_bad_seq == 2
    assert verify_chain([chain[1], chain[0]]).first_bad_seq == 0


def test_a_start_hash_that_is_not_hex_is_a_failed_check_not_a_crash() -> None:
    assert not verify_chain(_chain(1), start_hash="not hex").ok


@pytest.mark.parametrize("payload", [b"[]", b"", b"{", b'{"a":1} ', b"{}{}", b"\xff"])
def test_seal_refuses_a_payload_that_is_not_one_json_object(payload: bytes) -> None:
    with pytest.raises(InvalidEvent):
        seal(0, "k", 0, payload, GENESIS_HASH)
