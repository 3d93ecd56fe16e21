"""The order rules that the writer enforces and the reader re-checks."""

from __future__ import annotations


class OrderError(ValueError):
    """A message that breaks the order rules (`MessageOrder`)."""


class MessageOrder:
    """State machine of the order rules: ``(rollouts+ update)+ task``, repeated per task.

    Tasks are numbered 0, 1, 2, ...; updates within a task 0, 1, 2, ...; rollouts globally 0,
    1, 2, ... without gaps, and within an update's batch by ``index`` 0, 1, 2, ... Every update
    follows its rollouts, every task its last update. All policies have the same dimension.
    """

    def __init__(self, n_tasks: int) -> None:
        self.n_tasks = n_tasks
        self.task = 0  # id of the task in progress
        self.update = 0  # index of the next update within the task
        self.next_rollout = 0  # global index of the next rollout
        self.task_first = 0  # first rollout of the task in progress
        self.batch: list[int] | None = None  # [task, update, first, count] awaiting its update
        self.dim: int | None = None

    def check_dim(self, d: int, what: str) -> None:
        if self.dim is None:
            self.dim = d
        elif d != self.dim:
            raise OrderError(f"{what} has dimension {d}, earlier policies have {self.dim}")

    def rollouts(self, task: int, update: int, index: int, first: int, count: int) -> None:
        """``count`` rollouts starting at global index ``first`` and batch position ``index``."""
        if self.task >= self.n_tasks:
            raise OrderError(f"rollouts after the last of n_tasks={self.n_tasks} tasks")
        if first != self.next_rollout:
            raise OrderError(f"rollout {first} where rollout {self.next_rollout} was expected")
        if self.batch is None:
            if (task, update, index) != (self.task, self.update, 0):
                raise OrderError(
                    f"rollouts of task {task} update {update} (index {index}) where task "
                    f"{self.task} update {self.update} index 0 was expected"
                )
            self.batch = [task, update, first, count]
        else:
            b_task, b_update, _, b_count = self.batch
            if (task, update, index) != (b_task, b_update, b_count):
                raise OrderError(
                    f"rollouts of task {task} update {update} (index {index}) before the "
                    f"/update of task {b_task} update {b_update} (expected index {b_count})"
                )
            self.batch[3] += count
        self.next_rollout += count

    def rollout_unread(self, first: int) -> None:
        """One rollout whose fields were not decoded: only its global index is checked, and it
        joins the batch of the task and update in progress."""
        if self.task >= self.n_tasks:
            raise OrderError(f"rollouts after the last of n_tasks={self.n_tasks} tasks")
        if first != self.next_rollout:
            raise OrderError(f"rollout {first} where rollout {self.next_rollout} was expected")
        if self.batch is None:
            self.batch = [self.task, self.update, first, 1]
        else:
            self.batch[3] += 1
        self.next_rollout += 1

    def update_msg(self, task: int, update: int, rollout: int) -> None:
        if self.batch is None:
            raise OrderError(f"/update of task {task} update {update} without its rollouts")
        b_task, b_update = self.batch[0], self.batch[1]
        if (task, update) != (b_task, b_update):
            raise OrderError(
                f"/update of task {task} update {update} after the rollouts of task {b_task} "
                f"update {b_update}"
            )
        if rollout != self.next_rollout - 1:
            raise OrderError(
                f"/update.rollout={rollout} but its batch ends at rollout {self.next_rollout - 1}"
            )
        self.batch = None
        self.update += 1

    def task_msg(self, task: int, first: int, last: int, rollouts_used: int) -> None:
        if self.batch is not None:
            raise OrderError(
                f"/task {task} before the /update of task {self.batch[0]} update {self.batch[1]}"
            )
        if task != self.task:
            raise OrderError(f"/task {task} where task {self.task} was expected")
        if self.update == 0:
            raise OrderError(f"/task {task} has no updates")
        expect = (self.task_first, self.next_rollout - 1)
        if (first, last) != expect:
            raise OrderError(
                f"/task {task} says first_rollout={first}, last_rollout={last}; its rollouts "
                f"are {expect[0]}..{expect[1]}"
            )
        if rollouts_used != last - first + 1:
            raise OrderError(
                f"/task {task} says rollouts_used={rollouts_used}, but it covers "
                f"{last - first + 1} rollouts"
            )
        self.task += 1
        self.update = 0
        self.task_first = self.next_rollout
