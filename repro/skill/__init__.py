"""The parameterized skill: training data from recordings, charts, the estimator, fitting.

May import dmc_dart, repro.core, repro.learning and repro.recording.
"""
