"""Authorship, proved offline from the ledger file and a public key the reader trusts.

The hash chain proves integrity, not authorship: anyone can extend or rewrite it and recompute every hash. The
governor therefore seals the (seq, hash) of the last event of each batch with its Ed25519 key, and the store keeps
the seals beside the chain. An event at seq e is *covered* when a seal exists on some seq s >= e that

- is a valid signature by the trusted key (``SealVerifier.check``), and
- names the hash the chain has at s (the chain then links s back to e, hash by hash),

and the chain up to s verifies (each hash recomputed). A seal by another key, or one naming a hash that is not
the chain's (a ledger rewritten after it was sealed), covers nothing: such seals are counted, and the first of
them (by seq) is named. Coverage is a prefix: every event up to the highest good seal is covered, and the first
event after it is the first one whose authorship is not proven.

One pass over the chain, holding only the seals (memory O(seals)); each seal's signature is checked once, and only
when its hash is the chain's.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from ledger import Envelope, LedgerStore
from ledger.chain import ChainVerifier
from ledger.trust import Seal, SealVerifier


@dataclass(frozen=True)
class Authorship:
    """What a check of a ledger's seals against one trusted key found."""

    key: str  # the trusted public key, hex
    events: int  # events in the ledger (its verified prefix when the chain breaks)
    covered_through: int | None  # the last seq covered by a good seal (None: not even seq 0)
    first_uncovered: int | None  # the first seq not covered (None: every event is)
    reason: str | None  # why first_uncovered is not covered, naming the first bad seal if there is one
    seals_checked: int
    bad_seals: int
    first_bad_seal: str | None = None  # what is wrong with the first bad seal (by seq), if any

    @property
    def proven(self) -> bool:
        return self.first_uncovered is None

    def as_dict(self) -> dict[str, object]:
        return {"checked": True, "key": self.key, "proven": self.proven, "events": self.events,
                "covered_through": self.covered_through, "first_uncovered": self.first_uncovered,
                "reason": self.reason, "seals_checked": self.seals_checked, "bad_seals": self.bad_seals,
                "first_bad_seal": self.first_bad_seal}


class SealWalk:
    """Judges `seals` against `verifier` while the chain streams past (``watch``), then says what is covered."""

    def __init__(self, seals: Iterable[tuple[Seal, str]], verifier: SealVerifier) -> None:
        self._verifier = verifier
        self._by_seq: dict[int, list[tuple[Seal, str]]] = {}
        for seal, key in seals:
            self._by_seq.setdefault(seal.seq, []).append((seal, key))
        self._good: list[int] = []  # seqs of good seals, ascending
        self._checked = 0
        self._bad: list[tuple[int, str]] = []  # (seq, what is wrong) of each bad seal, by seq

    def watch(self, envelopes: Iterable[Envelope]) -> Iterator[Envelope]:
        """`envelopes`, passed through unchanged; each one's seals are judged on the way."""
        by_seq = self._by_seq
        for env in envelopes:
            if env.seq in by_seq:
                self._judge(env.seq, env.hash, by_seq.pop(env.seq))
            yield env

    def _judge(self, seq: int, chain_hash: str, seals: list[tuple[Seal, str]]) -> None:
        trusted = self._verifier.public_key
        good = False
        for seal, key in seals:
            self._checked += 1
            if seal.hash != chain_hash:
                why: str | None = (f"the seal on seq {seq} names hash {seal.hash[:12]}…, the chain has "
                                   f"{chain_hash[:12]}… (the ledger was changed after it was sealed)")
            else:
                why = self._verifier.check(seal)
                if why is not None and key != trusted:
                    why = f"the seal on seq {seq} is signed by key {key[:16]}…, not the trusted key {trusted[:16]}…"
            if why is None:
                good = True
            else:
                self._bad.append((seq, why))
        if good:
            self._good.append(seq)

    def result(self, events: int) -> Authorship:
        """The coverage of the first `events` events (those whose chain verified)."""
        for seq in sorted(self._by_seq):  # seals on seqs the verified chain never reached
            for _ in self._by_seq[seq]:
                self._checked += 1
                self._bad.append((seq, f"the seal on seq {seq} is past the ledger's {events} verified events"))
        self._by_seq.clear()
        i = bisect.bisect_left(self._good, events)  # good seals within the verified prefix
        covered = self._good[i - 1] if i else None
        after = covered + 1 if covered is not None else 0
        first = after if after < events else None
        reason = None
        if first is not None:
            j = bisect.bisect_left(self._bad, (first, ""))  # the first bad seal that could have covered `first`
            if self._checked == 0:
                why = "the ledger holds no seals"
            elif j < len(self._bad):
                why = self._bad[j][1]
            else:
                why = "no seal on it or after it"
            reason = (f"seq {first} is not covered by a valid seal of the governor key "
                      f"{self._verifier.public_key[:16]}…: {why}")
        return Authorship(self._verifier.public_key, events, covered, first, reason, self._checked, len(self._bad),
                          self._bad[0][1] if self._bad else None)


def check_authorship(store: LedgerStore, verifier: SealVerifier) -> Authorship:
    """Which events of `store` are covered by a valid seal of `verifier`'s key (one pass; hashes recomputed)."""
    walk = SealWalk(store.seals(), verifier)
    chain = ChainVerifier()
    chain.extend(walk.watch(store.read()))
    return walk.result(chain.count)
