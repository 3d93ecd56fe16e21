"""repro: reproduce and extend "Learning Parameterized Skills" (da Silva, Konidaris & Barto 2012).

The library behind the ``repro`` command: DMP policies (`repro.learning.dmp`), a fast batched
simulator of
the dart domain (`repro.learning.engine`), PoWER (`repro.learning.power`), MCAP recordings
(`repro.recording`),
chart discovery and the parameterized skill (`repro.skill.charts`, `repro.skill.estimator`), the
experiments
(`repro.learning.experiment`, `repro.study.reproduce`) and the Rerun views (`repro.present.view`).
"""

__version__ = "0.1.0"
