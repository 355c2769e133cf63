"""The bus: one interface, `Bus` (defined in governor.service.bus, where the governor service can name it, and
re-exported here), two implementations (in-memory in bus_memory; Zenoh in bus_zenoh), and the key matching both
share. The protocol's docstring holds the semantics every implementation keeps."""

from __future__ import annotations

from functools import lru_cache

from governor.service.bus import Bus, Closeable

__all__ = ["Bus", "Closeable", "key_matches"]


@lru_cache(maxsize=4096)
def key_matches(expr: str, key: str) -> bool:
    """Zenoh-style matching of a key against an expression with `*` (one chunk) and `**` (any chunks)."""
    if "*" not in expr:
        return expr == key  # chunk by chunk equality of the same split is string equality
    e, k = expr.split("/"), key.split("/")

    def go(i: int, j: int) -> bool:
        if i == len(e):
            return j == len(k)
        if e[i] == "**":
            return any(go(i + 1, jj) for jj in range(j, len(k) + 1))
        if j == len(k):
            return False
        return (e[i] == "*" or e[i] == k[j]) and go(i + 1, j + 1)

    return go(0, 0)
