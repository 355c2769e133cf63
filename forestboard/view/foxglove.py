"""A mission view in Foxglove: on file (`export`, a chunked, indexed MCAP) and served for playback (`serve`).

The only module that imports `foxglove` (foxglove-sdk: its MCAP writer, its WebSocket server and its well-known
schemas; no protocol is written by hand here). Both draw the same message stream, built from a
`replay.views.MissionView`, with simulated time as message time (tick × tick length):

- `/map` (SceneUpdate): the static obstacles of the declared map, once at the start;
- `/map/blocked` (SceneUpdate): cells learnt blocked, whenever that set changes;
- `/map/constraints` (SceneUpdate): keepouts and site windows while they are in force;
- `/sites` (SceneUpdate): task sites, coloured by node state, whenever a state changes;
- `/paths` (SceneUpdate): the committed paths (line strips) from commit until the commitment ends;
- `/robots` (SceneUpdate, frame-locked to each robot's frame: a footprint of the robot's size, an arrow along
  its heading, its name) and `/tf` (FrameTransforms map → robot, turned by the heading; interpolated at 5 Hz of
  simulated time between recorded poses, never past the last: forestboard/view/fleet.py);
- `/log` (Log): one entry per commit, rejection (with the failing predicates), repair and other incidents;
- `/energy` (JSON with a described schema): every robot's energy, one field per robot, for the Plot panel;
- `/robots/status` (JSON): per robot its state, energy %, current node and queue, for a fleet panel;
- `/progress` (JSON, forestboard.view.progress_channel): the mission's counts at the end of every epoch.

Every scene message carries the whole of its topic's state (delete-all, then the entities), so a seek shows the
right scene from the latest message of each topic alone; the playback server re-sends those on a seek."""

from __future__ import annotations

import bisect
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from typing import Any

import foxglove
from foxglove import channels as fc
from foxglove import messages as fm
from foxglove.websocket import (
    Capability,
    ChannelView,
    Client,
    PlaybackCommand,
    PlaybackControlRequest,
    PlaybackState,
    PlaybackStatus,
)

from forestboard.view import fleet, palette
from forestboard.view.progress_channel import progress_record, progress_schema
from replay.views import MissionView

SCENE_TOPICS = ("/map", "/map/blocked", "/map/constraints", "/sites", "/paths", "/robots")
TOPICS = (*SCENE_TOPICS, "/tf", "/log", "/energy", "/robots/status", "/progress")
LEVELS = {"info": fm.LogLevel.Info, "warning": fm.LogLevel.Warning, "error": fm.LogLevel.Error}
FRAME = "map"

Stream = list[tuple[int, str, Any]]  # (log time ns, topic, message), in time order


def _channels(view: MissionView, ctx: foxglove.Context) -> dict[str, Any]:
    chans: dict[str, Any] = {t: fc.SceneUpdateChannel(t, context=ctx) for t in SCENE_TOPICS}
    chans["/tf"] = fc.FrameTransformsChannel("/tf", context=ctx)
    chans["/log"] = fc.LogChannel("/log", context=ctx)
    chans["/energy"] = foxglove.Channel("/energy", schema=fleet.energy_schema(view), context=ctx)
    chans["/robots/status"] = foxglove.Channel("/robots/status", schema=fleet.status_schema(), context=ctx)
    chans["/progress"] = foxglove.Channel("/progress", schema=progress_schema(), context=ctx)
    return chans


def export(view: MissionView, out_path: str, *, pose_hz: float = fleet.POSE_HZ) -> int:
    """Write the view as a chunked, indexed MCAP at `out_path` (replacing it); returns the messages written.
    `pose_hz`: interpolated robot poses per simulated second (0: the recorded poses alone)."""
    ctx = foxglove.Context()
    chans = _channels(view, ctx)
    stream = build_stream(view, pose_hz=pose_hz)
    with foxglove.open_mcap(out_path, allow_overwrite=True, context=ctx) as writer:
        writer.write_metadata("forestboard", {
            "mission": view.mission, "scenario": view.scenario, "seed": str(view.seed), "method": view.method,
            "version": str(view.version), "head_hash": view.head_hash, "tick_s": str(view.tick_s)})
        for t, topic, msg in stream:
            chans[topic].log(msg, log_time=t)
    return len(stream)


# --- the message stream -------------------------------------------------------------------------------------


def _ns(view: MissionView, tick: int) -> int:
    return int(round(tick * view.tick_s * 1e9))


def _stamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _colour(hex_colour: str, a: float = 1.0) -> fm.Color:
    r, g, b = palette.rgb(hex_colour)
    return fm.Color(r=r, g=g, b=b, a=a)


def _pose(x: float, y: float, z: float = 0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z), orientation=fm.Quaternion(w=1.0))


def _cells(view: MissionView, cells: Any, colour: fm.Color, height: float) -> list[fm.CubePrimitive]:
    m = view.map
    size = fm.Vector3(x=m.cell_m, y=m.cell_m, z=height)
    return [fm.CubePrimitive(pose=_pose(*m.center(c), height / 2), size=size, color=colour) for c in cells]


def _update(ns: int, entities: list[fm.SceneEntity]) -> fm.SceneUpdate:
    """A whole topic state: delete every entity, then add these."""
    wipe = fm.SceneEntityDeletion(timestamp=_stamp(ns), type=fm.SceneEntityDeletionType.All)
    return fm.SceneUpdate(deletions=[wipe], entities=entities)


def _entity(ns: int, eid: str, frame: str = FRAME, **prims: Any) -> fm.SceneEntity:
    return fm.SceneEntity(timestamp=_stamp(ns), frame_id=frame, id=eid, frame_locked=frame != FRAME, **prims)


def _map(view: MissionView, ns: int) -> fm.SceneUpdate:
    m = view.map
    w, h = m.width * m.cell_m, m.height * m.cell_m
    border = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineLoop, thickness=0.1, color=_colour("#000000"),
                              points=[fm.Point3(x=x, y=y) for x, y in ((0, 0), (w, 0), (w, h), (0, h))])
    floor = fm.CubePrimitive(pose=_pose(w / 2, h / 2, -0.01), size=fm.Vector3(x=w, y=h, z=0.02),
                             color=_colour("#f4f4f0"))
    walls = _cells(view, m.static_blocked, _colour(palette.OBSTACLE), 1.0)
    return _update(ns, [_entity(ns, "floor", cubes=[floor], lines=[border]),
                        _entity(ns, "obstacles", cubes=walls)])


def _blocked(view: MissionView, tick: int, ns: int) -> fm.SceneUpdate:
    cells = sorted(view.blocked_at(tick) - set(view.map.static_blocked))
    return _update(ns, [_entity(ns, "learnt-blocked", cubes=_cells(view, cells, _colour(palette.LEARNT_BLOCKED), 0.7))])


def _constraints(view: MissionView, tick: int, ns: int) -> fm.SceneUpdate:
    ents = []
    for s in view.constraints:
        if s.live(tick) and s.cells:
            hue = palette.WINDOW if s.guard == "window" else palette.KEEPOUT
            text = fm.TextPrimitive(pose=_pose(*view.map.center(s.cells[0]), 1.0), billboard=True, font_size=14,
                                    scale_invariant=True, color=_colour(hue), text=f"{s.type} {s.id}")
            ents.append(_entity(ns, f"constraint/{s.id}", cubes=_cells(view, s.cells, _colour(hue, 0.35), 0.1),
                                texts=[text]))
    return _update(ns, ents)


def _sites(view: MissionView, tick: int, ns: int) -> fm.SceneUpdate:
    states, size = view.node_states(tick), view.map.cell_m * 0.8
    ents = []
    for node, (x, y, known) in view.sites.items():
        if known > tick:
            continue
        state = states.get(node, "open")
        sphere = fm.SpherePrimitive(pose=_pose(x, y, size / 2), size=fm.Vector3(x=size, y=size, z=size),
                                    color=_colour(palette.STATE_COLOURS.get(state, "#000000")))
        meta = [fm.KeyValuePair(key="node", value=node), fm.KeyValuePair(key="state", value=state)]
        ents.append(fm.SceneEntity(timestamp=_stamp(ns), frame_id=FRAME, id=f"site/{node}", metadata=meta,
                                   spheres=[sphere]))
    return _update(ns, ents)


def _paths(view: MissionView, tick: int, ns: int) -> fm.SceneUpdate:
    ents = []
    for cm in view.commitments:
        if not (cm.tick <= tick and (cm.ended is None or tick < cm.ended)):
            continue
        for robot, path in cm.paths.items():
            if len(path) < 2:
                continue
            pts = [fm.Point3(x=x, y=y, z=0.05) for x, y in map(view.map.center, path)]
            line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.2, points=pts,
                                    color=_colour(palette.robot_colour(view.robots, robot), 0.8))
            ents.append(_entity(ns, f"path/{cm.node}/{robot}", lines=[line]))
    return _update(ns, ents)


def _robots(view: MissionView, ns: int) -> fm.SceneUpdate:
    """Each robot in its own frame (turned by its heading): a footprint of its body's size, an arrow along its
    heading (+x of its frame) and its name."""
    ents, d = [], 2 * fleet.FOOTPRINT_RADIUS_M
    for r in view.robots:
        colour = _colour(palette.robot_colour(view.robots, r))
        body = fm.CylinderPrimitive(pose=_pose(0, 0, 0.2), size=fm.Vector3(x=d, y=d, z=0.4), bottom_scale=1,
                                    top_scale=1, color=colour)
        arrow = fm.ArrowPrimitive(pose=_pose(0, 0, 0.45), shaft_length=d * 0.6, shaft_diameter=d * 0.12,
                                  head_length=d * 0.4, head_diameter=d * 0.3, color=_colour("#000000"))
        label = fm.TextPrimitive(pose=_pose(0, 0, 1.0), billboard=True, font_size=16, scale_invariant=True,
                                 color=colour, text=r)
        ents.append(_entity(ns, f"robot/{r}", frame=r, cylinders=[body], arrows=[arrow], texts=[label]))
    return _update(ns, ents)


def _ticks(view: MissionView) -> dict[str, set[int]]:
    """The ticks at which each scene topic's state changes."""
    out: dict[str, set[int]] = defaultdict(set)
    out["/sites"] = {t for t, _, _ in view.node_changes} | {k for _, _, k in view.sites.values()}
    out["/map/blocked"] = {t for t, _, _ in view.blocked_changes}
    for s in view.constraints:
        out["/map/constraints"] |= {s.start} | ({s.end} if s.end is not None else set())
    for cm in view.commitments:
        out["/paths"] |= {cm.tick} | ({cm.ended} if cm.ended is not None else set())
    for topic in ("/sites", "/map/blocked", "/map/constraints", "/paths"):
        out[topic] = {t for t in out[topic] | {0} if 0 <= t <= view.end_tick}
    return out


SCENES: dict[str, Callable[[MissionView, int, int], fm.SceneUpdate]] = {
    "/sites": _sites, "/map/blocked": _blocked, "/map/constraints": _constraints, "/paths": _paths,
}


def build_stream(view: MissionView, *, pose_hz: float = fleet.POSE_HZ) -> Stream:
    """Every message of the view, in time order (a stable order within one tick); robot poses interpolated at
    `pose_hz` per simulated second between recorded ones (0: recorded poses alone; forestboard/view/fleet.py)."""
    out: list[tuple[int, int, str, Any]] = []
    t0 = _ns(view, 0)
    out += [(t0, 0, "/map", _map(view, t0)), (t0, 0, "/robots", _robots(view, t0))]
    for topic, ticks in _ticks(view).items():
        out += [(_ns(view, t), 1, topic, SCENES[topic](view, t, _ns(view, t))) for t in sorted(ticks)]
    out += _motion(view, pose_hz)
    out += [(_ns(view, t), 2, "/progress", progress_record(t, view.seconds(t), c)) for t, c in view.progress]
    for line in view.logs:
        ns = _ns(view, line.tick)
        out.append((ns, 3, "/log", fm.Log(timestamp=_stamp(ns), level=LEVELS[line.level], message=line.text,
                                          name=line.kind)))
    out.sort(key=lambda m: (m[0], m[1]))
    return [(t, topic, msg) for t, _, topic, msg in out]


def _motion(view: MissionView, pose_hz: float) -> list[tuple[int, int, str, Any]]:
    """FrameTransforms (map → each robot placed then, turned by its heading) at every pose sample; at every
    reported tick, one energy record and one fleet status."""
    out: list[tuple[int, int, str, Any]] = []
    for ns, samples in fleet.pose_samples(view, pose_hz):
        stamp = _stamp(ns)
        tfs = [fm.FrameTransform(timestamp=stamp, parent_frame_id=FRAME, child_frame_id=r,
                                 translation=fm.Vector3(x=x, y=y, z=0.0), rotation=_turn(heading))
               for r, x, y, heading in samples]
        out.append((ns, 2, "/tf", fm.FrameTransforms(transforms=tfs)))
    for ns, status in fleet.status_records(view):
        tick = status["tick"]
        energy = {"tick": tick, "time_s": status["time_s"]} | {r["id"]: r["energy"] for r in status["robots"]}
        out.append((ns, 2, "/energy", energy))
        out.append((ns, 2, "/robots/status", status))
    return out


def _turn(heading: float) -> fm.Quaternion:
    x, y, z, w = fleet.heading_quaternion(heading)
    return fm.Quaternion(x=x, y=y, z=z, w=w)


# --- playback server ----------------------------------------------------------------------------------------


class _Player:
    """Plays a stream on its channels at the app's speed; the app's time bar seeks, plays and pauses it."""

    def __init__(self, stream: Stream, chans: dict[str, Any], end: int) -> None:
        self.stream, self.chans, self.end = stream, chans, end
        self.times = [t for t, _, _ in stream]
        self.start = self.times[0] if stream else 0
        self.i, self.now, self.speed = 0, self.start, 1.0
        self.status = PlaybackStatus.Paused
        self.anchor: tuple[int, int] | None = None  # (wall ns, log ns) when playing started
        self.lock = threading.Lock()
        self.backfill: set[str] = set()  # topics whose latest message at `now` must be (re)sent
        self.autoplay: tuple[float, int] | None = None  # (speed, start ns) to play at once a client subscribes

    def state(self, request_id: str | None, did_seek: bool = False) -> PlaybackState:
        return PlaybackState(status=self.status, current_time=self.now, playback_speed=self.speed,
                             did_seek=did_seek, request_id=request_id)

    def control(self, req: PlaybackControlRequest) -> PlaybackState:
        with self.lock:
            if req.seek_time is not None:
                self.now = max(self.start, min(req.seek_time, self.end))
                self.i = _first_after(self.times, self.now)
                self.backfill = set(TOPICS) - {"/log"}
                self.anchor = None
                if self.status is PlaybackStatus.Ended:
                    self.status = PlaybackStatus.Paused
            self.speed = min(max(req.playback_speed, 0.01), 1000.0) if req.playback_speed > 0 else self.speed
            self.anchor = None if self.anchor is None else (time.monotonic_ns(), self.now)
            if req.playback_command is PlaybackCommand.Play and self.status is not PlaybackStatus.Ended:
                self.status, self.anchor = PlaybackStatus.Playing, (time.monotonic_ns(), self.now)
            elif req.playback_command is PlaybackCommand.Pause and self.status is PlaybackStatus.Playing:
                self.status, self.anchor = PlaybackStatus.Paused, None
            return self.state(req.request_id, did_seek=req.seek_time is not None)

    def begin(self) -> None:
        """`forestboard play`: the first subscriber starts playback at the asked speed and time (lock held)."""
        if self.autoplay is not None:
            self.speed, start = self.autoplay
            self.now, self.autoplay = max(self.start, min(start, self.end)), None
            self.i, self.status, self.anchor = _first_after(self.times, self.now), PlaybackStatus.Playing, (
                time.monotonic_ns(), self.now)

    def step(self, server: Any) -> None:
        """Send what is due: the latest state of topics asked for, then the messages up to the playback time."""
        with self.lock:
            for topic in sorted(self.backfill):
                latest = _latest(self.stream, self.times, topic, max(self.now, self.start))
                if latest is not None:
                    self.chans[topic].log(latest[2], log_time=latest[0])
            self.backfill.clear()
            if self.status is not PlaybackStatus.Playing or self.anchor is None:
                return
            wall, log = self.anchor
            self.now = min(self.end, log + int((time.monotonic_ns() - wall) * self.speed))
            while self.i < len(self.stream) and self.times[self.i] <= self.now:
                t, topic, msg = self.stream[self.i]
                self.chans[topic].log(msg, log_time=t)
                self.i += 1
            server.broadcast_time(self.now)
            if self.i >= len(self.stream) and self.now >= self.end:
                self.status = PlaybackStatus.Ended
                server.broadcast_playback_state(self.state(None))


def _first_after(times: list[int], t: int) -> int:
    """The index of the first time in `times` later than `t`."""
    return bisect.bisect_right(times, t)


def _latest(stream: Stream, times: list[int], topic: str, t: int) -> tuple[int, str, Any] | None:
    """The last message of `topic` at or before `t` (the first one if none is that early)."""
    first = None
    for k in range(_first_after(times, t) - 1, -1, -1):
        if stream[k][1] == topic:
            return stream[k]
    for m in stream:
        if m[1] == topic:
            first = m
            break
    return first


class _Listener:
    """Routes the app's playback requests and subscriptions to the player."""

    def __init__(self, player: _Player) -> None:
        self.player = player

    def on_playback_control_request(self, req: PlaybackControlRequest) -> PlaybackState:
        return self.player.control(req)

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        with self.player.lock:
            self.player.backfill.add(channel.topic)
            self.player.begin()


def serve(view: MissionView, port: int, *, host: str = "127.0.0.1", ready: Callable[[int], None] | None = None,
          stop: threading.Event | None = None, play: tuple[float, int] | None = None) -> None:
    """Serve the view for playback to the Foxglove app at ws://host:port until `stop` is set (or Ctrl-C).
    `ready` is called with the bound port once the server listens (port 0 picks a free one). With `play`
    (speed, start ns) it plays from there once a client subscribes, and returns when playback ends."""
    ctx = foxglove.Context()
    chans = _channels(view, ctx)
    stream = build_stream(view)
    end = max(_ns(view, view.end_tick), stream[-1][0] if stream else 0)
    player = _Player(stream, chans, end)
    player.autoplay = play
    server = foxglove.start_server(
        name=f"forestboard {view.mission}", host=host, port=port, context=ctx,
        capabilities=[Capability.PlaybackControl, Capability.Time], playback_time_range=(player.start, end),
        server_listener=_Listener(player))  # type: ignore[arg-type]
    try:
        if ready is not None:
            ready(server.port)
        while (stop is None or not stop.is_set()) and not (play and player.status is PlaybackStatus.Ended):
            player.step(server)
            time.sleep(0.02)  # playback pacing: 50 sends a second
    finally:
        server.stop()


def live_server(view: MissionView, port: int, *, host: str = "127.0.0.1",
                listener: Any = None) -> tuple[Any, Callable[[int, str, Any], None]]:
    """A server for a mission as it runs (forestboard/view/live.py): `view`'s channels (the declaration's view is
    enough) and the server's time; returns the server (`port`, `broadcast_time`, `stop`) and log(ns, topic, msg)."""
    ctx = foxglove.Context()
    chans = _channels(view, ctx)
    server = foxglove.start_server(name=f"forestboard {view.mission} (live)", host=host, port=port, context=ctx,
                                   capabilities=[Capability.Time], server_listener=listener)
    keep = (ctx, chans)  # the context and channels live as long as `log` does (a dropped context closes them)
    return server, lambda t, topic, msg: keep[1][topic].log(msg, log_time=t)


def stream_counts(view: MissionView, *, pose_hz: float = fleet.POSE_HZ) -> Iterator[tuple[str, int]]:
    """(topic, messages) of the view's stream, for a summary line."""
    counts: dict[str, int] = defaultdict(int)
    for _, topic, _ in build_stream(view, pose_hz=pose_hz):
        counts[topic] += 1
    yield from sorted(counts.items())
