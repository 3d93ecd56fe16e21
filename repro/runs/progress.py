"""The live progress of a run over its tasks (`repro run`, the re-run of `repro verify`)."""

from __future__ import annotations

import sys

from repro.core.progress import Bar
from repro.learning.experiment import TaskOutcome

__all__ = ["Progress"]


class Progress:
    """Live progress of a run over its tasks on stderr (`repro.core.progress.Bar`).

    On a terminal: a tqdm bar over tasks (count, elapsed, ETA) whose postfix shows the task being
    learned, its update and the best distance so far, with one line per finished task printed
    above it. Not on a terminal (CI logs, pipes): one plain line per finished task with the
    counts, elapsed time and ETA. With ``quiet``: nothing.
    """

    def __init__(self, n_tasks: int, quiet: bool = False, stream=None, tty: bool | None = None):

        self.n, self.quiet = n_tasks, quiet
        self.stream = stream or sys.stderr
        self.solved = 0
        self._bar: Bar | None = None
        self._tty = tty
        self.done = 0

    def _open(self):

        if self._bar is None:
            self._bar = Bar(
                "run",
                self.n,
                "tasks",
                quiet=self.quiet,
                stream=self.stream,
                tty=self._tty,
                every=0.0,  # line mode: a line per task
                initial=self.done,
            )
        return self._bar

    def _postfix(self, extra: str = "") -> str:
        return ", ".join(p for p in (extra, f"{self.solved} solved") if p)

    def batch(self, task_id: int, update: int, max_updates: int, best: float) -> None:
        """After each batch of rollouts: `best` is the task's best distance so far (m)."""
        bar = self._open()
        if bar.tty and not self.quiet:
            bar.set_postfix(
                self._postfix(
                    f"task {task_id} update {update}/{max_updates}, best so far {best * 100:.1f} cm"
                )
            )

    def task_done(self, task_id: int, target, outcome: TaskOutcome) -> None:
        self.done += 1
        self.solved += int(outcome.solved)
        bar = self._open()
        status = "solved" if outcome.solved else "NOT solved"
        text = (
            f"task {task_id} ({target[0]:+.2f}, {target[1]:.2f}) m {status} after "
            f"{outcome.updates_used} updates, best {outcome.best_distance * 100:.1f} cm"
        )
        if bar.tty:
            bar.write(text)
            bar.update(1, postfix=self._postfix())
        else:
            bar.update(1, postfix=self._postfix(text))

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
