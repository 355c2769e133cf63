"""2D world: pymunk physics, terrain/cost fields, path planning, scenario generators and fault schedules. Imports nothing of the project."""

from sim2d.errors import BadParameter, NoPath, Sim2dError, UnknownRobot, UnknownScenario
from sim2d.forest import Counts, counts, cross_tree_edges, final_forest
from sim2d.generators.generate import DEFAULT_ROBOTS, NAMES, ROBOTS_RANGE, SIZED, generate, robot_count
from sim2d.scenario import (
    Fault,
    FloatGrid,
    Grounding,
    Obstacle,
    Rect,
    Robot,
    Scenario,
    Station,
    Task,
    Terrain,
    Truth,
    Zone,
    decode,
    encode,
    execution_energy,
    frozen_grid,
    known_blocked,
    true_blocked,
)

__all__ = [
    "DEFAULT_ROBOTS", "NAMES", "ROBOTS_RANGE", "SIZED", "BadParameter", "Counts", "Fault", "FloatGrid", "Grounding", "NoPath", "Obstacle", "Rect",
    "Robot", "Scenario", "Sim2dError", "Station", "Task", "Terrain", "Truth", "UnknownRobot", "UnknownScenario", "Zone",
    "counts", "cross_tree_edges", "decode", "encode", "execution_energy", "final_forest", "generate", "robot_count",
    "frozen_grid", "known_blocked", "true_blocked",
]
