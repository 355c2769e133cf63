"""A writer process for the crash test: appends in a bounded loop and prints each acknowledged seq."""

from __future__ import annotations

import os
import sys

import msgspec

from ledger import MCAPStore, PendingEvent, open_ledger


def main(path: str, limit: int) -> None:
    store = open_ledger(path, "a")[0] if os.path.exists(path) else MCAPStore.create(path)
    print(f"ready {store.head().count}", flush=True)
    for _ in range(limit):
        head = store.head()
        n = 1 + head.count % 3
        pad = 40 if head.count % 2 else 1500  # every other batch is big enough to be a zstd chunk
        batch = [PendingEvent("tick", msgspec.json.encode({"i": head.count + k, "pad": "x" * pad}), head.count + k)
                 for k in range(n)]
        sealed = store.append(batch, head.hash)
        print(sealed[-1].seq, flush=True)
    store.close()


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
