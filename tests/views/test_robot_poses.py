"""The robots in the Foxglove export between their records: poses interpolated on the segment between two recorded
poses of a robot (at least 5 Hz of simulated time, never past its last record), headings along the motion,
footprints of the robot's body size, and a fleet status channel. The recorded poses are read straight from the
ledger's events, not from the view that draws them; the control (`--pose-hz 0`) shows only the recorded ones."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from governor.events import FeedbackRecorded, MissionDeclared
from sim2d.scenario import ROBOT_RADIUS_M
from view_support import proto_fields

Record = tuple[int, float, float]  # (log time ns, x, y)


def _export(ledger: Path, out: Path, *flags: str) -> dict[str, list[tuple[int, bytes]]]:
    done = subprocess.run([sys.executable, "-m", "forestboard", "export", str(ledger), "--foxglove", str(out),
                           *flags], capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr
    return _read(out)


def _read(out: Path) -> dict[str, list[tuple[int, bytes]]]:
    by_topic: dict[str, list[tuple[int, bytes]]] = {}
    with out.open("rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages(log_time_order=True):
            by_topic.setdefault(channel.topic, []).append((message.log_time, message.data))
    return by_topic


@pytest.fixture(scope="module")
def smooth_file(factory_ledger: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fleet") / "smooth.mcap"
    _export(factory_ledger, out)
    return out


@pytest.fixture(scope="module")
def smooth(smooth_file: Path) -> dict[str, list[tuple[int, bytes]]]:
    return _read(smooth_file)


@pytest.fixture(scope="module")
def recorded(factory_events: list, factory_view: object) -> dict[str, list[Record]]:
    """Each robot's recorded poses, from the ledger's events: the declared start, then every feedback."""
    tick_ns = round(factory_view.tick_s * 1e9)  # type: ignore[attr-defined]
    out: dict[str, list[Record]] = {}
    for _, ev in factory_events:
        if isinstance(ev, MissionDeclared):
            for r in ev.robots:
                out[r.id] = [(0, r.x, r.y)]
        elif isinstance(ev, FeedbackRecorded):
            track = out[ev.robot]
            if track[-1][0] == ev.tick * tick_ns:
                track.pop()  # two reports at one tick: the later one stands
            track.append((ev.tick * tick_ns, ev.x, ev.y))
    return out


def _double(fields: dict[int, list[object]], n: int) -> float:
    """A protobuf double field (absent: 0, proto3's default)."""
    raw = fields.get(n)
    return struct.unpack("<d", raw[0])[0] if raw else 0.0  # type: ignore[arg-type]


def _placements(by_topic: dict[str, list[tuple[int, bytes]]]) -> dict[str, list[tuple[int, float, float, float]]]:
    """robot -> [(log time, x, y, heading)] from /tf (FrameTransform: child 3, translation 4, rotation 5)."""
    out: dict[str, list[tuple[int, float, float, float]]] = {}
    for t, data in by_topic["/tf"]:
        for tf in proto_fields(data)[1]:
            f = proto_fields(tf)  # type: ignore[arg-type]
            child = f[3][0].decode()  # type: ignore[union-attr]
            xyz = proto_fields(f[4][0]) if 4 in f else {}  # type: ignore[arg-type]
            rot = proto_fields(f[5][0]) if 5 in f else {}  # type: ignore[arg-type]
            heading = 2 * math.atan2(_double(rot, 3), _double(rot, 4))
            out.setdefault(child, []).append((t, _double(xyz, 1), _double(xyz, 2), heading))
    return out


def _segment(track: list[Record], t: int) -> tuple[Record, Record]:
    """The two consecutive recorded poses around time t (t within the track)."""
    for a, b in zip(track, track[1:], strict=False):
        if a[0] <= t <= b[0]:
            return a, b
    raise AssertionError(f"time {t} outside the recorded poses {track[0][0]}..{track[-1][0]}")


def test_interpolated_poses_lie_on_the_segment_at_5_hz_and_never_past_the_last_record(
        smooth: dict[str, list[tuple[int, bytes]]], recorded: dict[str, list[Record]]) -> None:
    placed = _placements(smooth)
    assert set(placed) == set(recorded)
    moved = 0
    for robot, samples in placed.items():
        track = recorded[robot]
        times = [t for t, _, _, _ in samples]
        assert max(times) == track[-1][0], f"{robot} is placed after its last recorded pose"
        assert {t for t, _, _ in track} <= set(times), f"{robot}: a recorded pose is missing"
        assert max(b - a for a, b in zip(times, times[1:], strict=False)) <= 200_000_000, f"{robot}: under 5 Hz"
        for t, x, y, heading in samples:
            a, b = _segment(track, t)
            f = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
            assert (x, y) == pytest.approx((a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])), abs=1e-6)
            if a[0] < t < b[0] and math.hypot(b[1] - a[1], b[2] - a[2]) > 1e-6:
                moved += 1
                d = math.atan2(b[2] - a[2], b[1] - a[1]) - heading
                assert abs(math.atan2(math.sin(d), math.cos(d))) < 1e-6, f"{robot} does not face its motion"
    assert moved > 100, "the robots hardly move between records: the test shows nothing"


def test_without_interpolation_only_the_recorded_poses_are_shown(
        factory_ledger: Path, tmp_path: Path, smooth: dict[str, list[tuple[int, bytes]]],
        recorded: dict[str, list[Record]]) -> None:
    plain_topics = _export(factory_ledger, tmp_path / "plain.mcap", "--pose-hz", "0")
    plain = _placements(plain_topics)
    assert set(plain) == set(recorded)
    for robot, samples in plain.items():
        assert [t for t, _, _, _ in samples] == [t for t, _, _ in recorded[robot]]
        assert [c for _, x, y, _ in samples for c in (x, y)] == pytest.approx(
            [c for _, x, y in recorded[robot] for c in (x, y)])
    assert len(smooth["/tf"]) > 10 * len(plain_topics["/tf"])  # the same export with interpolation on


def test_robots_have_a_footprint_of_their_body_and_a_heading_arrow(smooth: dict[str, list[tuple[int, bytes]]],
                                                                  recorded: dict[str, list[Record]]) -> None:
    (_, data), = smooth["/robots"]
    entities = [proto_fields(e) for e in proto_fields(data)[2]]  # type: ignore[arg-type]
    assert len(entities) == len(recorded)
    for e in entities:
        assert e[5] == [1], "not frame-locked to the robot's frame"  # SceneEntity.frame_locked = 5
        cylinder = proto_fields(e[10][0])  # type: ignore[arg-type]  # SceneEntity.cylinders = 10
        size = proto_fields(cylinder[2][0])  # type: ignore[arg-type]  # CylinderPrimitive.size = 2
        assert (_double(size, 1), _double(size, 2)) == pytest.approx((2 * ROBOT_RADIUS_M, 2 * ROBOT_RADIUS_M))
        assert len(e[7]) == 1  # SceneEntity.arrows = 7: the heading


def test_fleet_status_gives_every_robot_state_energy_node_and_queue(smooth: dict[str, list[tuple[int, bytes]]],
                                                                    factory_events: list) -> None:
    records = [json.loads(data) for _, data in smooth["/robots/status"]]
    decl = next(ev for _, ev in factory_events if isinstance(ev, MissionDeclared))
    capacity = {r.id: r.capacity for r in decl.robots}
    last = {ev.robot: ev for _, ev in factory_events if isinstance(ev, FeedbackRecorded)}
    final = {r["id"]: r for r in records[-1]["robots"]}
    assert set(final) == set(capacity)
    for robot, ev in last.items():
        assert final[robot]["state"] == ev.status.value and final[robot]["node"] == ev.node
        assert final[robot]["energy_pct"] == pytest.approx(100 * ev.energy / capacity[robot], abs=0.05)
    assert any(r["queue"] for rec in records for r in rec["robots"]), "no robot ever has a queue"
    assert any(r["node"] for rec in records for r in rec["robots"])
    assert all(0 <= r["energy_pct"] <= 100 for rec in records for r in rec["robots"])


def test_the_status_channel_has_its_schema(smooth_file: Path) -> None:
    with smooth_file.open("rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        channel = next(c for c in summary.channels.values() if c.topic == "/robots/status")
        schema = json.loads(summary.schemas[channel.schema_id].data)
        for _, _, message in make_reader(f).iter_messages(topics=["/robots/status"]):
            jsonschema.validate(json.loads(message.data), schema)
