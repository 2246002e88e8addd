"""Analytic and published reference solutions used by the tests and benchmarks."""
