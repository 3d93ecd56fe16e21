"""dmc_dart: the dart throwing domain of "Learning Parameterized Skills" as a dm_control task.

Usage::

    import dmc_dart
    env = dmc_dart.load("throw", task_kwargs={"target": (2.0, 1.0)})

dm_control's own ``suite.load`` only finds dm_control's domains, hence this package's registry.
"""

from __future__ import annotations

from dmc_dart import dart, geometry
from dmc_dart.dart import (
    JOINTS,
    Physics,
    Throw,
    get_model_and_assets,
    surface_coordinate,
    surface_point,
    target_angle,
    validate_target,
)
from dmc_dart.geometry import (
    BASE_POSITION,
    CEILING,
    FLOOR,
    LEFT_WALL,
    REWARD_SCALE,
    RIGHT_WALL,
    ROOM_HALF_WIDTH,
    ROOM_HEIGHT,
    SUCCESS_RADIUS,
    SURFACE_LENGTH,
    SURFACE_NAMES,
    ballistic_hit,
    reward,
)

_DOMAINS = {"dart": dart}
ALL_TASKS = tuple(("dart", name) for name in dart.SUITE)

__all__ = [
    "ALL_TASKS",
    "BASE_POSITION",
    "CEILING",
    "FLOOR",
    "JOINTS",
    "LEFT_WALL",
    "REWARD_SCALE",
    "RIGHT_WALL",
    "ROOM_HALF_WIDTH",
    "ROOM_HEIGHT",
    "SUCCESS_RADIUS",
    "SURFACE_LENGTH",
    "SURFACE_NAMES",
    "Physics",
    "Throw",
    "ballistic_hit",
    "get_model_and_assets",
    "geometry",
    "load",
    "reward",
    "surface_coordinate",
    "surface_point",
    "target_angle",
    "validate_target",
]


def load(task_name: str = "throw", task_kwargs=None, environment_kwargs=None):
    """Returns the dm_control Environment of the dart domain's task `task_name`.

    Parameters
    ----------
    task_name : str
        A task of the registry (``"throw"``).
    task_kwargs : dict, optional
        The task's parameters: ``target`` (x, z) in metres, ``random`` (seed), ``time_limit``.
    environment_kwargs : dict, optional
        Passed to ``dm_control.rl.control.Environment``.
    """
    if task_name not in dart.SUITE:
        raise ValueError(f"unknown task {task_name!r}; the dart domain has {sorted(dart.SUITE)}")
    task_kwargs = dict(task_kwargs or {})
    if environment_kwargs is not None:
        task_kwargs["environment_kwargs"] = environment_kwargs
    return dart.SUITE[task_name](**task_kwargs)
