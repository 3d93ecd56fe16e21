"""Learning one skill sample: DMP policies, PoWER, the fast engine, the experiment loop.

May import dmc_dart and repro.core.
"""
