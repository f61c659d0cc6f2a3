"""Benchmarks: speed and accuracy targets, measured on the simulator and written to bench/results/."""
