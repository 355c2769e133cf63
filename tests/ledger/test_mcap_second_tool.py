"""Another tool can read the ledger: the plain mcap reader finds every event, each message fits its channel schema."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import msgspec
from mcap.reader import make_reader

from ledger import GENESIS_HASH, MCAPStore, Snapshot
from ledger_samples import events


def test_the_plain_mcap_reader_and_jsonschema_accept_every_message(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    with MCAPStore.create(path) as s:
        sealed = [*s.append(events(0, 4), GENESIS_HASH)]
        sealed += s.append(events(4, 1), s.head().hash)
        h = s.head()
        s.put_snapshot(Snapshot(version=5, head_hash=h.hash, state_digest="abc", state=msgspec.Raw(b'{"n":[1]}')))
        sealed += s.append(events(5, 3), s.head().hash)

    seen: list[dict[str, object]] = []
    topics: list[str] = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 4
        assert reader.get_header().profile == "forestboard"
        assert "forestboard.ledger" in {m.name for m in reader.iter_metadata()}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None and schema.encoding == "jsonschema" and channel.message_encoding == "json"
            doc = json.loads(message.data)
            jsonschema.validate(doc, json.loads(schema.data))
            topics.append(channel.topic)
            if channel.topic == "/forestboard/ledger":
                assert message.sequence == doc["events"][0]["seq"]
                assert message.log_time == doc["events"][0]["log_time"]
                seen.extend(doc["events"])
    assert topics == ["/forestboard/ledger"] * 2 + ["/forestboard/snapshot", "/forestboard/ledger"]
    assert [e["seq"] for e in seen] == list(range(8))
    assert [e["hash"] for e in seen] == [e.hash for e in sealed]
    assert [e["payload"] for e in seen] == [json.loads(ev.payload) for ev in events(0, 8)]
