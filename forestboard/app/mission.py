"""What names a mission on the command line, checked: the scenario (with its seed and stress) and the method.
Every command that starts, resumes or prepares a mission (`run`, `governor`, `keys`) and the evaluation grid
go through these, so a bad name or value is the same one line (UserError) wherever it is given."""

from __future__ import annotations

from forestboard.app.methods import Method, method
from forestboard.errors import UserError
from sim2d import NAMES, Scenario, Sim2dError, generate


def scenario_or_error(name: str, seed: int, stress: float = 0.0) -> Scenario:
    """The scenario `name` generated at `seed` and `stress`; UserError naming the valid ones otherwise."""
    if not 0.0 <= stress <= 1.0:  # NaN too
        raise UserError(f"--stress must be a number in [0, 1], not {stress:g}")
    try:
        return generate(name, seed, stress)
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

