"""CI gating on the audited metrics: `run --fail-on` and `audit --fail-on` exit 4 when any audited count they
name is above 0, with one line on stderr naming each count over the line. The counts are the independent
auditor's (replay.auditor.auditor; docs/counts.md), never the governor's own:

- `invalid`: invalid commitments (knowable and unforeseeable); `knowable`: the knowable ones only;
- `lock`: lock violations; `duplicate`: duplicate commitments; `abandoned`: abandoned mission work;
- `disruption`: disruption events of repairs outside their scope."""

from __future__ import annotations

from collections.abc import Mapping

from forestboard.errors import UserError

EXIT_GATED = 4
FAIL_ON: dict[str, str] = {
    "invalid": "invalid", "knowable": "invalid_knowable", "lock": "lock_violations", "duplicate": "duplicates",
    "abandoned": "abandoned", "disruption": "disruption_events",
}
FAIL_ON_HELP = (f"exit {EXIT_GATED} when any of these audited counts is above 0 (comma-separated): "
                f"{', '.join(FAIL_ON)}; e.g. --fail-on invalid,lock,duplicate,abandoned")


def fail_on(text: str | None) -> tuple[str, ...]:
    """The gates `--fail-on` names, checked (UserError, exit 2, for an unknown one)."""
    if text is None:
        return ()
    names = tuple(dict.fromkeys(x.strip() for x in text.split(",") if x.strip()))
    unknown = [n for n in names if n not in FAIL_ON]
    if unknown or not names:
        raise UserError(f"--fail-on {text!r}: {'unknown ' + ', '.join(unknown) if unknown else 'empty'}; "
                        f"choose from {', '.join(FAIL_ON)}")
    return names


def gate(metrics: Mapping[str, object], names: tuple[str, ...]) -> list[str]:
    """'invalid 55', ... for every named count above 0 (empty: the gate passes)."""
    out = []
    for n in names:
        value = metrics[FAIL_ON[n]]
        if isinstance(value, int) and value > 0:
            out.append(f"{n} {value}")
    return out


def gate_line(command: str, failed: list[str]) -> str:
    """The one line a failed gate prints."""
    return f"forestboard {command}: --fail-on: {', '.join(failed)} (audited counts above 0); exit {EXIT_GATED}"
