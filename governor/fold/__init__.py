"""The fold: `evolve(state, event)`, the one transition function (with its typed draft of each part of the State and
the forest's and blackboard's deltas), and the loop that reads a ledger through it."""
