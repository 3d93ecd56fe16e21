"""repro: reproduce and extend "Learning Parameterized Skills" (da Silva, Konidaris & Barto 2012).

The library behind the ``repro`` command: DMP policies (`repro.dmp`), a fast batched simulator of
the dart domain (`repro.engine`), PoWER (`repro.power`), MCAP recordings (`repro.recording`),
chart discovery and the parameterized skill (`repro.charts`, `repro.skill`), the experiments
(`repro.experiment`, `repro.reproduce`) and the Rerun views (`repro.view`).
"""

__version__ = "0.1.0"
