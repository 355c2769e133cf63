"""The composition root: running a mission, launching peers, the governor process, the methods catalogue, ledger I/O."""
