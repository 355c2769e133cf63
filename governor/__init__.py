"""The governor: canonical mission state (task forest + governed blackboard), events, evolve, ECT, verifier, commit, repair."""
