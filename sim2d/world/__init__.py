"""The simulated world: pymunk bodies in the static map, sensing, faults and truth."""
