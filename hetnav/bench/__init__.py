"""Benchmarks (``hetnav bench ...``): speed targets measured against reference implementations."""
