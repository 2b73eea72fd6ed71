"""Benchmarks (`make bench`): speed and memory, reported, never asserted in tests."""
