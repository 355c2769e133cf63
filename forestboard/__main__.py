"""`python -m forestboard`: the same command line as the `forestboard` script (how `run` starts its peer and
agent processes with the interpreter it runs in)."""

from forestboard.cli import entry

entry()
