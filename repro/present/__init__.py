"""Presentation: the report's matplotlib figures, the Rerun view and its viewer process.

May import every stage above it; only repro.bench (the view's benchmark) and repro.cli
import it. The Rerun view (the package
`repro.present.view`) draws what the skill stage computed (`repro.skill.analysis`) and imports
neither repro.learning.engine nor repro.skill.charts.
"""
