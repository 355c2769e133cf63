"""Canonical bytes. Everything hashed or compared (events, state digests) is encoded by one deterministic
msgspec JSON encoder: dict keys sorted, so bytes never depend on insertion order."""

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
