"""Benchmark scripts (``acs-bench``)."""
