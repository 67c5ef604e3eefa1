"""Benchmarks (`make bench`): figures and ratios measured in one run, written to BENCHMARKS.md."""
