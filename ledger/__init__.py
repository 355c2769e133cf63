"""Append-only, hash-chained event ledger: envelopes, canonical codec, stores (memory, MCAP). Imports nothing of the project."""
