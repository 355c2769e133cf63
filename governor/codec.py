"""Canonical bytes. Everything hashed or compared (events, state digests) is encoded by one deterministic
msgspec JSON encoder: dict keys sorted, so bytes never depend on insertion order.

The deterministic encoder only sorts string keys; the state keeps a few dicts keyed by map cell (int), so
`canonical_state` first turns every key into its string form (msgspec.to_builtins(str_keys=True)) — the JSON
decoder turns them back into ints for dict[int, ...] fields."""

from __future__ import annotations

import hashlib
from typing import Any

import msgspec

_ENCODER = msgspec.json.Encoder(order="deterministic")


def canonical(obj: Any) -> bytes:
    """Canonical JSON bytes of a msgspec-encodable value."""
    return _ENCODER.encode(obj)


def digest(obj: Any) -> str:
    """sha256 hex of the canonical bytes of `obj`."""
    return hashlib.sha256(_ENCODER.encode(obj)).hexdigest()


def canonical_state(obj: Any) -> bytes:
    """Canonical JSON bytes of a value whose dicts may have non-string keys."""
    return _ENCODER.encode(msgspec.to_builtins(obj, str_keys=True))
