"""What a fork changes from its epoch on: the method (the gated governor refuses what the ungated one committed),
the site faults (one taken out of the seeded schedule, one added), the agent (recorded answers before, the new
backend's after); and every bad request is one line and exit 2 before any file is written."""

from __future__ import annotations

from pathlib import Path

import pytest

from forestboard.app.agents import AgentSpec
from forestboard.app.fork import ReplayedBackend, fork_mission
from forestboard.cli import main
from governor.events import AgentAnswered, FeedbackRecorded
from governor.model import RobotStatus
from ledger import MCAPStore
from peers.sources.agent import Prompt, Reply
from replay.compare import compare, read_side
from whatif_support import events, record


@pytest.fixture(scope="module")
def factory(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record(tmp_path_factory.mktemp("factory"), "factory", "ours")


def _compared(a: Path, b: Path) -> dict:  # type: ignore[type-arg]
    with MCAPStore.open(a, "r") as sa, MCAPStore.open(b, "r") as sb:
        return compare(read_side(sa), read_side(sb))


def _broken_ticks(path: Path, robot: str) -> list[int]:
    return [e.tick for e in events(path) if isinstance(e, FeedbackRecorded) and e.robot == robot
            and e.status is RobotStatus.BROKEN]


@pytest.mark.timeout(300)
def test_the_gated_governor_refuses_what_the_ungated_one_committed(tmp_path: Path) -> None:
    ungated = record(tmp_path, "factory", "noisy-agent-unverified")
    first = _compared(ungated, ungated)["first_knowable_invalid_epoch"]["a"]
    assert first is not None
    gated = tmp_path / "gated.mcap"
    fork_mission(str(ungated), first, gated, method="noisy-agent")
    cmp = _compared(ungated, gated)
    at_fork = next(e for e in cmp["epochs"] if e["epoch"] == first)
    refused = [x for x in at_fork["only_a"] if "refused_by_other" in x]
    assert any("knowable" in x.get("invalid", {}).values() for x in refused), at_fork
    assert cmp["metrics"]["invalid_knowable"]["b"] < cmp["metrics"]["invalid_knowable"]["a"]
    # control: the same fork without a change of method commits what the original committed
    same = tmp_path / "same.mcap"
    fork_mission(str(ungated), first, same)
    assert _compared(ungated, same)["commitments"]["only_a"] == 0


@pytest.mark.timeout(300)
def test_without_a_breakdown_of_the_seeded_schedule_the_robot_never_breaks(factory: Path, tmp_path: Path) -> None:
    assert _broken_ticks(factory, "r11"), "the seeded schedule breaks r11 down in the original"
    out = tmp_path / "no-f01.mcap"
    result, forked = fork_mission(str(factory), 50, out, remove=["r11:breakdown@1714"])
    assert forked.removed == ("f01",) and _broken_ticks(out, "r11") == [] and result.metrics.valid


@pytest.mark.timeout(300)
def test_a_breakdown_added_from_the_fork_point_on_breaks_the_robot(factory: Path, tmp_path: Path) -> None:
    assert _broken_ticks(factory, "r05") == []
    out = tmp_path / "r05-down.mcap"
    fork_mission(str(factory), 50, out, add=["r05:breakdown@1200/300"])
    ticks = _broken_ticks(out, "r05")
    assert ticks and min(ticks) >= 1200 and max(ticks) < 1200 + 300 + 20


def test_an_agent_in_a_fork_answers_from_the_record_before_the_fork_point() -> None:
    asked: list[int] = []

    class Then:
        name = "then"

        def ask(self, prompt: Prompt) -> Reply:
            asked.append(prompt.epoch)
            return Reply(text='{"proposals": []}')

    said = {e: AgentAnswered(epoch=e, source="agent", view_digest="d", outcome="ok", response=f"r{e}")
            for e in (1, 2, 3)}
    backend = ReplayedBackend(said, 3, Then())
    prompt = lambda e: Prompt(source="agent", epoch=e, view={}, digest="d", state=None)  # type: ignore[arg-type]  # noqa: E731
    assert [backend.ask(prompt(e)).text for e in (1, 2)] == ["r1", "r2"] and asked == []
    backend.ask(prompt(3))
    backend.ask(prompt(4))
    assert asked == [3, 4]


@pytest.mark.timeout(300)
def test_a_fork_of_an_agent_mission_replays_its_answers_and_goes_on_with_the_named_agent(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    original = record(tmp_path, "factory", "ours", name="agent", agent=AgentSpec())
    out = tmp_path / "fork.mcap"
    for flags, says in ((["--peers", "inproc"], "name the agent that answers from epoch 30 on"),
                        (["--peers", "processes", "--agent", "scripted"], "use --peers inproc")):
        assert main(["fork", str(original), "--epoch", "30", "--ledger", str(out), *flags]) == 2
        assert says in capsys.readouterr().err and not out.exists()
    fork_mission(str(original), 30, out, agent=AgentSpec())
    cmp = _compared(original, out)
    assert cmp["identical_metrics"] and cmp["commitments"]["only_a"] == cmp["commitments"]["only_b"] == 0


@pytest.mark.timeout(300)
@pytest.mark.parametrize("flags, says", [
    (["--epoch", "0"], "--epoch 0 is out of range"),
    (["--epoch", "100000"], "out of range"),
    (["--epoch", "5", "--method", "flat-bb"], "a fork keeps the declared blackboard"),
    (["--epoch", "5", "--method", "no-risk-cost"], "a fork keeps the declared β"),
    (["--epoch", "5", "--method", "nonesuch"], "unknown method"),
    (["--epoch", "5", "--without-fault", "r99:breakdown"], "names no fault of the seeded schedule"),
    (["--epoch", "5", "--without-fault", "f02"], "a fork changes robot and task faults only"),
    (["--epoch", "5", "--without-fault", "r05:meltdown@3"], "expected TARGET:KIND@TICK"),
    (["--epoch", "90", "--without-fault", "f01"], "before the fork point"),
    (["--epoch", "50", "--fault", "r05:breakdown@100"], "before the fork point"),
    (["--epoch", "50", "--fault", "r99:breakdown@1200"], "no robot 'r99'"),
    (["--epoch", "5", "--agent", "scripted"], "declares no agent source"),
])
def test_a_bad_fork_request_is_one_line_and_exit_2_before_any_file_is_written(
        factory: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], says: str) -> None:
    out = tmp_path / "fork.mcap"
    code = main(["fork", str(factory), *flags, "--peers", "inproc", "--ledger", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and says in err and len(err.splitlines()) == 1, err
    assert not out.exists()


def test_a_fork_never_overwrites_a_ledger(factory: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fork", str(factory), "--epoch", "5", "--peers", "inproc", "--ledger", str(factory)]) == 2
    assert "never overwrites" in capsys.readouterr().err


@pytest.mark.timeout(300)
def test_a_fork_at_another_stress_takes_that_stress_s_robot_and_task_faults_from_its_first_tick(
        factory: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from sim2d import generate

    _, forked = fork_mission(str(factory), 30, tmp_path / "s1.mcap", stress=1.0)
    kinds = ("breakdown", "energy_anomaly", "task_failure")
    seeded, drawn = generate("factory", 42, 0.0).faults, generate("factory", 42, 1.0).faults
    assert forked.removed == tuple(f.id for f in seeded if f.kind in kinds and f.tick >= forked.tick)
    assert [(a.kind, a.tick, a.robot, a.task) for a in forked.added] == [
        (f.kind, f.tick, f.robot, f.task) for f in drawn if f.kind in kinds and f.tick >= forked.tick]
    assert forked.added and "stress 0 -> 1" in forked.change
    with pytest.raises(SystemExit) as exited:  # argparse's own refusal of the value
        main(["fork", str(factory), "--epoch", "30", "--stress", "2", "--ledger", str(tmp_path / "x.mcap")])
    assert exited.value.code == 2 and "a stress level is in [0, 1]" in capsys.readouterr().err


def test_a_damaged_original_is_one_line_and_exit_3_before_anything_runs(
        factory: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    damaged = tmp_path / "damaged.mcap"
    data = bytearray(factory.read_bytes())
    data[len(data) // 2:len(data) // 2 + 64] = b"\0" * 64
    damaged.write_bytes(bytes(data))
    out = tmp_path / "fork.mcap"
    assert main(["fork", str(damaged), "--epoch", "5", "--peers", "inproc", "--ledger", str(out)]) == 3
    err = capsys.readouterr().err.strip()
    assert "ledger damaged at seq" in err and len(err.splitlines()) == 1 and not out.exists()
