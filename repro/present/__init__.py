"""Presentation: the report's matplotlib figures, the Rerun view and its viewer process.

May import every stage above it; nothing but repro.cli imports it. The Rerun view (the package
`repro.present.view`) draws what the skill stage computed (`repro.skill.analysis`) and imports
neither repro.learning.engine nor repro.skill.charts.
"""
