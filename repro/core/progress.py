"""Live progress on stderr for long work (`repro run`, `repro reproduce`, `repro verify`).

One `Bar` per stage, with a count (tasks, runs, fitted skills), the elapsed time and an ETA:

* on a terminal, a tqdm bar redrawn in place (``postfix`` carries e.g. the best distance so
  far);
* when stderr is not a terminal (CI logs, a pipe), plain lines: one every 10% of the stage and
  at least every 30 s, and always the last one, e.g.
  ``train: 4/10 runs (40%), 12.1 s elapsed, ETA 18 s``;
* with ``quiet``, nothing.

Work done in worker processes is counted in the parent as each job's future completes.
"""

from __future__ import annotations

import math
import sys
import time
from typing import IO, Any

__all__ = ["Bar", "format_seconds"]


def format_seconds(s: float) -> str:
    """12 s, 3 min 05 s, 1 h 02 min."""
    if not math.isfinite(s):
        return "?"
    s = max(0.0, s)
    if s < 60:
        return f"{s:.0f} s" if s >= 10 else f"{s:.1f} s"
    m, sec = divmod(int(round(s)), 60)
    if m < 60:
        return f"{m} min {sec:02d} s"
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min"


class Bar:
    """A progress bar over `total` items of one stage (see the module docstring).

    Parameters
    ----------
    desc : the stage's name ("train", "tasks").
    total : number of items.
    unit : what an item is, plural ("runs", "tasks", "fitted skills").
    quiet : print nothing.
    stream : default sys.stderr.
    tty : force terminal (True) or line (False) mode; default: ``stream.isatty()``.
    every : line mode: print when another `every` fraction of the stage is done.
    interval : line mode: print at least every `interval` seconds while items complete.
    """

    def __init__(
        self,
        desc: str,
        total: int,
        unit: str,
        *,
        quiet: bool = False,
        stream: IO[str] | None = None,
        tty: bool | None = None,
        every: float = 0.1,
        interval: float = 30.0,
        initial: int = 0,
    ) -> None:
        self.desc, self.total, self.unit = desc, int(total), unit
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        if tty is None:
            tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.tty = tty
        self.every, self.interval = every, interval
        self.n = int(initial)
        self.postfix = ""
        self._t0 = time.perf_counter()
        self._start_n = self.n
        self._last_line_t = self._t0
        self._last_line_step = -1
        self._tqdm: Any = None
        self._last_refresh = 0.0
        if not quiet and tty:
            from tqdm import tqdm

            # no monitor thread (it only nudges stalled bars): a process running no thread but
            # its main one can fork its worker pools (repro.jobs.executors.worker_context)
            tqdm.monitor_interval = 0
            self._tqdm = tqdm(
                total=self.total,
                initial=self.n,
                desc=desc,
                unit=" " + unit,
                file=self.stream,
                dynamic_ncols=True,
                leave=True,
                bar_format="{desc}: {bar} {n_fmt}/{total_fmt}{unit} "
                "[{elapsed}<{remaining}]{postfix}",
            )

    # -- numbers -------------------------------------------------------------------------

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self._t0

    def eta(self) -> float:
        """Seconds left at the rate so far (inf before the first item)."""
        done = self.n - self._start_n
        if done <= 0:
            return math.inf
        return self.elapsed / done * (self.total - self.n)

    def line(self) -> str:
        """The line-mode text of the current state."""
        pct = 100.0 * self.n / self.total if self.total else 100.0
        text = (
            f"{self.desc}: {self.n}/{self.total} {self.unit} ({pct:.0f}%), "
            f"{format_seconds(self.elapsed)} elapsed"
        )
        if self.n < self.total:
            text += f", ETA {format_seconds(self.eta())}"
        if self.postfix:
            text += f"; {self.postfix}"
        return text

    # -- updates -------------------------------------------------------------------------

    def set_postfix(self, text: str) -> None:
        """Extra state shown after the counts (terminal: redrawn at most 10 times a second)."""
        self.postfix = text
        if self._tqdm is not None:
            now = time.perf_counter()
            refresh = now - self._last_refresh >= 0.1
            if refresh:
                self._last_refresh = now
            self._tqdm.set_postfix_str(text, refresh=refresh)

    def update(self, k: int = 1, postfix: str | None = None) -> None:
        """`k` more items done."""
        self.n = min(self.total, self.n + k)
        if postfix is not None:
            self.postfix = postfix
        if self.quiet:
            return
        if self._tqdm is not None:
            if postfix is not None:
                self._tqdm.set_postfix_str(postfix, refresh=False)
            self._tqdm.update(k)
            return
        step = (
            int(self.n / self.total / self.every + 1e-9)
            if self.total and self.every > 0
            else self.n
        )
        now = time.perf_counter()
        if (
            self.n >= self.total
            or step > self._last_line_step
            or now - self._last_line_t >= self.interval
        ):
            self._last_line_step, self._last_line_t = step, now
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def write(self, text: str) -> None:
        """A message line that does not break the bar (terminal) or a plain line."""
        if self.quiet:
            return
        if self._tqdm is not None:
            self._tqdm.write(text, file=self.stream)
        else:
            self.stream.write(text + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self._tqdm is not None:
            self._tqdm.close()
            self._tqdm = None

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
