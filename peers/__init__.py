"""Robot peers and proposal sources, and the bus adapters (the only modules that import zenoh)."""
