"""Experiments over many runs: the adaptive study, comparisons, Monte Carlo."""
