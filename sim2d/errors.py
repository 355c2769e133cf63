"""Errors raised by sim2d. One root, `Sim2dError`; subclasses carry what a caller needs to report the problem."""

from __future__ import annotations


class Sim2dError(Exception):
    """Root of every error sim2d raises on purpose."""


class UnknownScenario(Sim2dError):
    """`generate` was asked for a name it does not know."""

    def __init__(self, name: str, valid: tuple[str, ...]) -> None:
        super().__init__(f"unknown scenario {name!r}; valid names: {', '.join(valid)}")
        self.name = name
        self.valid = valid


class BadParameter(Sim2dError):
    """A generator or world parameter is out of range (negative seed, stress outside 0..1, ...)."""

    def __init__(self, name: str, value: object, expected: str) -> None:
        super().__init__(f"{name}={value!r} is invalid: expected {expected}")
        self.name = name
        self.value = value
        self.expected = expected


class UnknownRobot(Sim2dError):
    """A world or truth query named a robot the scenario (or this world) does not hold."""

    def __init__(self, robot_id: str) -> None:
        super().__init__(f"unknown robot {robot_id!r}")
        self.robot_id = robot_id


class NoPath(Sim2dError):
    """The planner found no passable path between two cells."""

    def __init__(self, start: tuple[int, int], goal: tuple[int, int]) -> None:
        super().__init__(f"no passable path from cell {start} to cell {goal}")
        self.start = start
        self.goal = goal
