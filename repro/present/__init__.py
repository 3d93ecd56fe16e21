"""Presentation: the report's matplotlib figures, the Rerun view and its viewer process.

May import every stage above it; nothing but repro.cli imports it.
"""
