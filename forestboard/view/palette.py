"""Colours shared by the pictures and the Foxglove scene, so a robot or a node state looks the same in both."""

from __future__ import annotations

# one colour per robot: 24 distinct ones (CIE76 colour difference ≥ 23 between any two, each far from the map's
# floor; picked greedily from matplotlib's qualitative maps, the first nine kept as before), cycled beyond 24
ROBOT_COLOURS = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22",
    "#637939", "#c5b0d5", "#a6761d", "#ff9896", "#1b9e77", "#e7298a", "#393b79", "#7f7f7f", "#e6ab02",
    "#fdae6b", "#74c476", "#7b4173", "#b15928", "#6baed6", "#b5cf6b",
)

# node state -> colour of its task site
STATE_COLOURS = {
    "open": "#b0b0b0", "ready": "#6baed6", "committed": "#3182bd", "running": "#fd8d3c", "blocked": "#9e4fbf",
    "completed": "#31a354", "failed": "#d62728", "frozen": "#17becf", "abandoned": "#252525",
}

# commitment outcome -> colour of its Gantt bar
OUTCOME_COLOURS = {"completed": "#31a354", "failed": "#d62728", "released": "#fdae6b", "in progress": "#6baed6"}

OBSTACLE = "#4a4a4a"
LEARNT_BLOCKED = "#8b1a1a"
KEEPOUT = "#e31a1c"
WINDOW = "#ff9900"


def robot_colour(robots: tuple[str, ...], robot: str) -> str:
    return ROBOT_COLOURS[robots.index(robot) % len(ROBOT_COLOURS)] if robot in robots else "#000000"


def rgb(hex_colour: str) -> tuple[float, float, float]:
    h = hex_colour.lstrip("#")
    return (int(h[0:2], 16) / 255, int(h[2:4], 16) / 255, int(h[4:6], 16) / 255)
