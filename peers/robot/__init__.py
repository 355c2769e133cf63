"""A robot peer: its sans-I/O logic, its terrain belief, and the runner that puts it on the bus."""
