"""Scenario generators: the factory and the construction benchmarks, behind one `generate` entry point."""
