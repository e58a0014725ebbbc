"""Benchmarks shipped with the suite: ``python -m rawmpc_lit.bench <name> [--json]``."""
