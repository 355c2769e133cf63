"""The ledger channel's schema describes every event kind (generated from the event Structs), and every message of
a mission's ledger file validates against the schema the file itself carries."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import msgspec
import pytest
import synthetic
from mcap.reader import make_reader

from governor.errors import BadEnvelope
from governor.events import EVENT_KINDS, EpochEnded, FeedbackRecorded, ObstacleSeen
from governor.fold.ledger_fold import decode_envelope
from governor.service.journal import Journal, ledger_schema
from ledger import BATCH_SCHEMA_NAME, Envelope, MCAPStore, open_ledger


def _mission_ledger(path: Path) -> int:
    with MCAPStore.create(path, batch_schema=ledger_schema()) as store:
        journal = Journal(store, snapshot_every=100)
        journal.append([synthetic.declaration(nodes=30, robots=4, seed=3)], 0)
        batch: list = []
        for e in synthetic.drive(journal.state, seed=3):
            batch.append(e)
            if isinstance(e, EpochEnded):
                journal.append(batch, e.tick * 1000)
                batch = []
        if batch:
            journal.append(batch, 0)
        return journal.state.version


def test_the_schema_names_every_event_kind_with_its_fields() -> None:
    schema = json.loads(ledger_schema())
    jsonschema.Draft202012Validator.check_schema(schema)
    payload = schema["properties"]["events"]["items"]["properties"]["payload"]
    defs = [schema["$defs"][ref["$ref"].rsplit("/", 1)[1]] for ref in payload["anyOf"]]
    by_kind = {d["properties"]["kind"]["enum"][0]: d for d in defs}
    assert set(by_kind) == EVENT_KINDS
    assert {"epoch", "tick"} <= set(by_kind["epoch-started"]["required"])
    assert "proposal" in by_kind["proposal-received"]["properties"]
    assert "discriminator" not in json.dumps(schema)


def test_every_message_of_a_mission_ledger_validates_against_the_schema_it_carries(tmp_path: Path) -> None:
    path = tmp_path / "m.mcap"
    count = _mission_ledger(path)
    kinds, snapshots = set(), 0
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        schemas = {s.name: s for s in reader.get_summary().schemas.values()}  # type: ignore[union-attr]
        assert schemas[BATCH_SCHEMA_NAME].data == ledger_schema()
        validators: dict[int, jsonschema.Draft202012Validator] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None and schema.encoding == "jsonschema" and channel.message_encoding == "json"
            v = validators.setdefault(schema.id, jsonschema.Draft202012Validator(json.loads(schema.data)))
            doc = json.loads(message.data)
            v.validate(doc)
            if channel.topic == "/forestboard/ledger":
                kinds.update(e["kind"] for e in doc["events"])
            else:
                snapshots += 1
    assert count > 200 and snapshots >= 2 and {"mission-declared", "feedback", "commit"} <= kinds


def test_the_schema_rejects_a_payload_that_is_no_event(tmp_path: Path) -> None:
    v = jsonschema.Draft202012Validator(json.loads(ledger_schema()))
    envelope = {"seq": 0, "kind": "epoch-started", "log_time": 0, "prev_hash": "0" * 64, "hash": "0" * 64}
    v.validate({"events": [{**envelope, "payload": {"kind": "epoch-started", "epoch": 1, "tick": 10}}]})
    with pytest.raises(jsonschema.ValidationError):
        v.validate({"events": [{**envelope, "payload": {"kind": "epoch-started", "epoch": "one", "tick": 10}}]})
    with pytest.raises(jsonschema.ValidationError):
        v.validate({"events": [{**envelope, "payload": {"kind": "no-such-kind"}}]})


def test_a_ledger_with_the_generated_schema_reopens_for_append_and_keeps_it(tmp_path: Path) -> None:
    path = tmp_path / "m.mcap"
    _mission_ledger(path)
    store, rec = open_ledger(path, "a")
    store.close()
    assert rec.reason is None
    with MCAPStore.open(path) as again:
        assert again.recovery.index_used
    with open(path, "rb") as f:
        schemas = {s.name: s for s in make_reader(f).get_summary().schemas.values()}  # type: ignore[union-attr]
    assert schemas[BATCH_SCHEMA_NAME].data == ledger_schema()


def test_an_observation_of_the_old_single_struct_shape_is_refused_with_a_reason() -> None:
    old = (b'{"kind":"feedback","epoch":1,"robot":"r1","tick":0,"x":0.0,"y":0.0,"energy":1.0,"observations":'
           b'[{"kind":"obstacle","cells":[3],"values":[],"node":null,"until":null,"attrs":null,"expansion":[],'
           b'"add_preds":[]}]}')
    env = Envelope(seq=7, kind="feedback", log_time=0, payload=msgspec.Raw(old), prev_hash="", hash="")
    with pytest.raises(BadEnvelope, match=r"seq 7: payload is not a known event .*unknown field `values`"):
        decode_envelope(env)
    new = old.replace(b',"values":[],"node":null,"until":null,"attrs":null,"expansion":[],"add_preds":[]', b"")
    event = decode_envelope(Envelope(seq=7, kind="feedback", log_time=0, payload=msgspec.Raw(new), prev_hash="",
                                     hash=""))
    assert isinstance(event, FeedbackRecorded) and event.observations == (ObstacleSeen(cells=(3,)),)
