"""Ctrl-C and SIGTERM end every long-running command within seconds: exit 130 / 143, one line, no traceback, the
ledger still replays, no process it started left behind (`bench/bench_stop.py` runs the same rounds 20 times
per command; here a few). And the two ways a stopped command used to stay alive, each with its control: a
clean-up that blocks is cut short by the watchdog, and threads a library leaves running do not keep an
interrupted command from exiting."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import bench_stop

pytestmark = [pytest.mark.network, pytest.mark.timeout(300)]


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return bench_stop.finished_ledger(tmp_path_factory.mktemp("stop"))


@pytest.mark.parametrize(("target", "sig"), [
    ("run", signal.SIGINT), ("run", signal.SIGTERM), ("governor", signal.SIGINT), ("peer", signal.SIGTERM),
    ("router", signal.SIGINT), ("view", signal.SIGTERM),
])
def test_a_signal_ends_the_command_cleanly(target: str, sig: signal.Signals, finished: Path,
                                           tmp_path: Path) -> None:
    scenario = "medium" if target in ("governor", "peer") else "factory"  # a few robots: medium runs long enough
    # the 5 s bound is bench_stop's, on purpose loaded; here a hang check that a busy CI machine cannot fail
    r = bench_stop.one_round(target, sig, tmp_path, limit=15.0, finished=finished, scenario=scenario)
    if r.skipped:
        pytest.skip("the mission ended before the signal")
    assert r.problems == [] and r.code == bench_stop.EXPECTED[sig], (r.problems, r.code)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("after", [0.15, 0.6])
def test_a_signal_during_start_up_is_exit_130_or_143_too(sig: signal.Signals, after: float, tmp_path: Path) -> None:
    """A signal that arrives while the command is still importing, parsing or connecting. (The interpreter's own
    start, the first ~50 ms, is before any handler can be installed: a signal then ends it as the system does.)"""
    proc = subprocess.Popen([sys.executable, "-m", "forestboard", "peer", "--robot", "r01", "--insecure",
                             "--connect", f"tcp/127.0.0.1:{bench_stop.free_port()}", "--timeout", "30"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(after)  # the interpreter is up; the command's imports are under way, or it is connecting
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == bench_stop.EXPECTED[sig], err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 2, err  # the --insecure notice, the line


STUCK = textwrap.dedent("""
    import sys, threading, time
    from forestboard.stopping import StopSignals, exit_now, CLEANUP_S
    guarded = sys.argv[1] == "guarded"
    def command():
        try:
            print("ready", flush=True)
            time.sleep(60)
        finally:
            if sys.argv[2] == "stuck-cleanup":
                threading.Event().wait()  # a clean-up that never returns (a session that does not close)
    def main():
        if not guarded:
            try:
                command()
            except KeyboardInterrupt:
                return 130
        with StopSignals("demo"):
            try:
                command()
            except KeyboardInterrupt:
                print("forestboard demo: interrupted", file=sys.stderr)
                return 130
    if sys.argv[2] == "stuck-thread":
        threading.Thread(target=threading.Event().wait, daemon=False).start()  # a thread that never ends
    code = main()
    if guarded:
        exit_now(code, atexit_handlers=True)
    sys.exit(code)
""")


def _interrupted(mode: str, case: str, tmp_path: Path) -> tuple[int | None, str]:
    script = tmp_path / "stuck.py"
    script.write_text(STUCK)
    proc = subprocess.Popen([sys.executable, str(script), mode, case], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "ready\n"
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            return None, ""  # still alive
        return proc.returncode, err
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)  # reaped, its pipes closed


@pytest.mark.timeout(90)
@pytest.mark.parametrize("case", ["stuck-cleanup", "stuck-thread"])
def test_a_stuck_clean_up_or_thread_does_not_keep_an_interrupted_command_alive(case: str, tmp_path: Path) -> None:
    code, err = _interrupted("guarded", case, tmp_path)
    assert code == 130, err
    line, = err.strip().splitlines()
    assert line.startswith("forestboard demo: interrupted") and "Traceback" not in err
    # the control: the same program without the stop handling is still alive 15 s after Ctrl-C
    assert _interrupted("plain", case, tmp_path)[0] is None
