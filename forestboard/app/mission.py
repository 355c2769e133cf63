"""What names a mission on the command line, checked: the scenario (with its seed and stress) and the method.
Every command that starts, resumes or prepares a mission (`run`, `governor`, `keys`) and the evaluation grid
go through these, so a bad name or value is the same one line (UserError) wherever it is given."""

from __future__ import annotations

from forestboard.app.methods import Method, method
from forestboard.errors import UserError
from sim2d import NAMES, ROBOTS_RANGE, SIZED, Scenario, Sim2dError, generate, robot_count


def scenario_or_error(name: str, seed: int, stress: float = 0.0, robots: int | None = None) -> Scenario:
    """The scenario `name` generated at `seed`, `stress` and, for a sized scenario, `robots` (None: its default);
    UserError naming the valid ones otherwise (and for a robot count given to a scenario of fixed size)."""
    if not 0.0 <= stress <= 1.0:  # NaN too
        raise UserError(f"--stress must be a number in [0, 1], not {stress:g}")
    if name in NAMES:
        try:
            robot_count(name, robots)
        except Sim2dError:
            raise UserError(robots_error(name, robots)) from None
    try:
        return generate(name, seed, stress, robots)
    except Sim2dError as err:
        text = str(err)
        raise UserError(text if all(n in text for n in NAMES) else f"{text} (valid scenarios: {', '.join(NAMES)})") \
            from None


def method_or_error(name: str) -> Method:
    """The method called `name`; UserError listing the known ones otherwise."""
    try:
        return method(name)
    except KeyError as err:
        raise UserError(str(err.args[0])) from None



def robots_error(name: str, robots: int | None) -> str:
    """The one line refusing `--robots` for scenario `name`."""
    if name not in SIZED:
        return f"--robots: scenario {name} has a fixed fleet; only {', '.join(SIZED)} takes a robot count"
    lo, hi = ROBOTS_RANGE
    return f"--robots must be an integer from {lo} to {hi}, not {robots}"
