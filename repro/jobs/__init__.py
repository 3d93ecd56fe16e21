"""Running jobs: the executors (in this process, a local process pool, Ray).

Imports repro.core only: it knows nothing of what its jobs compute (the study hands them in, with
the warm-up each worker runs first).
"""
