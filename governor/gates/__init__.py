"""The baselines' gates: the shared coarse gate (and the flat one), beside the verifier the full method uses."""
