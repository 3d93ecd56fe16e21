"""Benchmarks: the simulator's and the recording's speed (`repro bench`), the executors side by
side on one sweep, the Rerun view's size and speed, and the synthetic run they write.

May import every stage above it (it measures them); only repro.cli imports it.
"""
