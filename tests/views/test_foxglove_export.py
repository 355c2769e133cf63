"""The exported Foxglove MCAP read back with the plain `mcap` reader: well-known or described schemas, message
counts that match the ledger, a chunked and indexed file, simulated time as message time."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from governor.events import FeedbackRecorded
from replay.views import MissionView
from view_support import ledger_log_facts, proto_fields

WELL_KNOWN = {"foxglove.SceneUpdate", "foxglove.FrameTransforms", "foxglove.Log"}


@pytest.fixture(scope="module")
def exported(factory_ledger: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("export") / "factory.foxglove.mcap"
    done = subprocess.run([sys.executable, "-m", "forestboard", "export", str(factory_ledger), "--foxglove",
                           str(out)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"wrote {out}")
    return out


def _read(path: Path) -> tuple[object, dict[str, list[tuple[int, bytes]]]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        by_topic: dict[str, list[tuple[int, bytes]]] = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((message.log_time, message.data))
    return summary, by_topic


def test_the_file_is_chunked_indexed_and_uses_foxglove_schemas(exported: Path) -> None:
    summary, by_topic = _read(exported)
    assert summary is not None and summary.statistics is not None
    assert summary.chunk_indexes, "no chunk index: the file is not chunked and indexed"
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        if schema.encoding == "protobuf":
            assert schema.name in WELL_KNOWN, schema.name
            assert channel.message_encoding == "protobuf"
        else:
            assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json")
            described = json.loads(schema.data)
            assert described["type"] == "object" and described["properties"], "an undescribed JSON schema"
    assert set(by_topic) == {"/map", "/map/blocked", "/map/constraints", "/sites", "/paths", "/robots", "/tf",
                             "/log", "/energy", "/robots/status", "/progress"}


def test_log_entries_match_the_ledgers_commits_rejections_and_repairs(exported: Path, factory_events: list) -> None:
    _, by_topic = _read(exported)
    names = Counter(proto_fields(data)[4][0].decode() for _, data in by_topic["/log"])  # Log.name = field 4
    facts = ledger_log_facts(factory_events)
    for kind in ("commit", "rejection", "repair"):
        assert names[kind] == facts[kind], kind
    texts = [proto_fields(data)[3][0].decode() for _, data in by_topic["/log"]]
    assert any(t.startswith("rejected ") and "failed " in t for t in texts)


def test_poses_and_energy_follow_the_feedback_in_simulated_time(exported: Path, factory_view: MissionView,
                                                               factory_events: list) -> None:
    summary, by_topic = _read(exported)
    feedback = [ev for _, ev in factory_events if isinstance(ev, FeedbackRecorded)]
    ticks = {0} | {ev.tick for ev in feedback}
    tick_ns = int(factory_view.tick_s * 1e9)
    assert {t * tick_ns for t in ticks} <= {t for t, _ in by_topic["/tf"]}  # every recorded pose is there
    assert sorted(t for t, _ in by_topic["/energy"]) == sorted(t * tick_ns for t in ticks)
    assert summary.statistics.message_end_time == factory_view.end_tick * tick_ns  # the mission end
    schema = json.loads(next(s.data for s in summary.schemas.values()
                             if s.encoding == "jsonschema" and json.loads(s.data)["title"] == "forestboard.RobotEnergy"))
    records = [json.loads(data) for _, data in by_topic["/energy"]]
    for record in records:
        jsonschema.validate(record, schema)
    last = feedback[-1]
    at_last = next(r for r in records if r["tick"] == last.tick)
    assert at_last[last.robot] == pytest.approx(last.energy)
    # one FrameTransform per robot in every /tf message (FrameTransforms.transforms = field 1): in a lockstep
    # factory mission every robot reports at every epoch, so every robot is placed at every pose time
    assert all(len(proto_fields(data)[1]) == len(factory_view.robots) for _, data in by_topic["/tf"])


def test_scene_messages_are_whole_states(exported: Path, factory_view: MissionView) -> None:
    _, by_topic = _read(exported)
    (t0, first_map), = by_topic["/map"]
    assert t0 == 0 and b"obstacles" in first_map
    last_sites = proto_fields(by_topic["/sites"][-1][1])
    assert len(last_sites[2]) == len(factory_view.sites)  # SceneUpdate.entities = field 2: every site, every time
    assert all(1 in proto_fields(data) for _, data in by_topic["/sites"])  # each begins with a delete-all
