"""Proposal sources: baseline allocators, the noisy proposer, repair and replanning, agents, and the source runner."""
