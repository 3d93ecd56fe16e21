"""A recorded run: `repro run`'s learning loop written to MCAP, resumed, verified.

May import dmc_dart, repro.core, repro.learning (the loop it records) and repro.recording (the
format it writes).
"""
