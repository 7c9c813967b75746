"""Baseline controllers (see the issue tracker: baselines and evaluation suite)."""
