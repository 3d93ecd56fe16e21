"""The paper's study: the pipeline of jobs, its metrics, the paper's numbers, ablations.

May import everything above it: dmc_dart, core, recording, jobs, learning, runs, skill.
"""
