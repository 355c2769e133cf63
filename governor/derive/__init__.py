"""What is derived from the state, never stored: the frontier, the ECT, the repair scope, the belief view, pricing."""
