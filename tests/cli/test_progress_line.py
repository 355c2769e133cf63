"""The progress of a run: on a terminal one line updated in place with %, epoch (of the cap) and ETA; elsewhere a
plain line per update; and the update of the epoch that ends the mission is always shown, so the last line says
where the mission ended (72/72, not the 71/72 of the last throttled update)."""

from __future__ import annotations

import io

from forestboard.app.progress import ProgressPrinter
from governor.service.progress import Progress


def _p(epoch: int, done: int, ended: bool = False) -> Progress:
    return Progress(epoch=epoch, completed=done, executable=72, commits=epoch, rejections=3 * epoch, lost=(),
                    max_epochs=1500, ended=ended)


def test_on_a_terminal_it_is_one_line_updated_in_place() -> None:
    out = io.StringIO()
    show = ProgressPrinter(False, stream=out, tty=True)
    show(_p(10, 36))
    show.last = 0.0  # the next update is due (updates come at most twice a second)
    show(_p(20, 54))
    text = out.getvalue()
    assert "\n" not in text and text.count("\r") == 2
    assert "epoch    20/1500" in text and "54/72" in text and "75.0%" in text and "ETA" in text
    show.close()
    assert out.getvalue().endswith("\n")


def test_elsewhere_it_is_a_plain_line_per_update() -> None:
    out = io.StringIO()
    show = ProgressPrinter(False, stream=out, tty=False)
    show(_p(10, 36))
    show.last = 0.0
    show(_p(20, 54))
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in out.getvalue() and "50.0%" in lines[0]


def test_the_update_that_ends_the_mission_is_always_shown() -> None:
    out = io.StringIO()
    show = ProgressPrinter(False, stream=out, tty=False)
    show(_p(97, 71))
    show(_p(98, 72, ended=True))  # right after the last one: throttled, were it not the end
    last = out.getvalue().splitlines()[-1]
    assert "72/72" in last and "100.0%" in last and "done in" in last


def test_quiet_says_nothing() -> None:
    out = io.StringIO()
    show = ProgressPrinter(True, stream=out, tty=True)
    show(_p(98, 72, ended=True))
    show.close()
    assert out.getvalue() == ""
