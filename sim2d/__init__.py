"""2D world: pymunk physics, terrain/cost fields, path planning, scenario generators and fault schedules. Imports nothing of the project."""
