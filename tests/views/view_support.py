"""Helpers the view tests share: the log facts a ledger holds, read straight from its events, and a minimal
protobuf reader for the top-level fields of a Foxglove message (no protobuf runtime needed)."""

from __future__ import annotations

from collections import Counter

from governor.events import Committed, RepairScoped, VerificationRecorded


def ledger_log_facts(events: list[tuple[str, object]]) -> Counter[str]:
    """How many commits, rejections and repairs the ledger records."""
    facts: Counter[str] = Counter()
    for _, ev in events:
        if isinstance(ev, Committed):
            facts["commit"] += 1
        elif isinstance(ev, VerificationRecorded) and not ev.verdict.ok:
            facts["rejection"] += 1
        elif isinstance(ev, RepairScoped):
            facts["repair"] += 1
    return facts


def proto_fields(data: bytes) -> dict[int, list[object]]:
    """Top-level fields of a protobuf message: field number -> values (ints for varints, bytes otherwise)."""
    out: dict[int, list[object]] = {}
    i = 0

    def varint() -> int:
        nonlocal i
        shift = value = 0
        while True:
            b = data[i]
            i += 1
            value |= (b & 0x7F) << shift
            shift += 7
            if not b & 0x80:
                return value

    while i < len(data):
        key = varint()
        number, wire = key >> 3, key & 7
        if wire == 0:
            value: object = varint()
        elif wire == 2:
            n = varint()
            value, i = data[i:i + n], i + n
        elif wire == 1:
            value, i = data[i:i + 8], i + 8
        elif wire == 5:
            value, i = data[i:i + 4], i + 4
        else:
            raise ValueError(f"unsupported wire type {wire}")
        out.setdefault(number, []).append(value)
    return out
