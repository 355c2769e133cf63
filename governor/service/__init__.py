"""The governor service: the single writer's inbox, journal and the bus protocol it talks through."""
