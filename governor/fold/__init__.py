"""The fold: `evolve(state, event)`, the one transition function, and the loop that reads a ledger through it."""
