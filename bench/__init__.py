"""Benchmarks of ``bin/pyramid bench`` (each module with a BENCH_NAME) and their report writing."""
