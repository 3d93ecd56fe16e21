"""Foundations every stage uses: the run configuration, safe file output, progress.

Imports nothing else of repro (only the standard library and third-party packages).
"""
