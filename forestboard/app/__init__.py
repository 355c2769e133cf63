"""The composition root: running a mission (session, launch), the governor and participant processes, the key
directory, agents, the methods catalogue, and reading ledgers for the commands."""
