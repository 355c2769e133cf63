"""Rebuild, audit, inspect and diff the mission state at any version of a ledger."""
