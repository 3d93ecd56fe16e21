"""dmc_dart: the dart throwing domain of "Learning Parameterized Skills" as a dm_control task.

Usage::

    import dmc_dart
    env = dmc_dart.load("throw", task_kwargs={"target": (2.0, 1.0)})

dm_control's own ``suite.load`` only finds dm_control's domains, hence this package's registry.
"""

from __future__ import annotations

import importlib

from dmc_dart import geometry
from dmc_dart.geometry import (
    BASE_POSITION,
    CEILING,
    FLOOR,
    GRAVITY,
    JOINTS,
    LEFT_WALL,
    REWARD_SCALE,
    RIGHT_WALL,
    ROOM_HALF_WIDTH,
    ROOM_HEIGHT,
    SUCCESS_RADIUS,
    SURFACE_LENGTH,
    SURFACE_NAMES,
    ballistic_hit,
    get_model_and_assets,
    reward,
    surface_coordinate,
    surface_point,
    target_angle,
    validate_target,
)

# The dm_control parts (the `dart` module, `Physics`, `Throw`, the registry) are imported on
# first use: importing dm_control's suite costs about a second, and the geometry above (all
# that `repro.learning.engine` and `repro predict` need) does not depend on it.
_LAZY = {"dart", "Physics", "Throw", "ALL_TASKS"}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'dmc_dart' has no attribute {name!r}")
    dart = importlib.import_module("dmc_dart.dart")

    values = {
        "dart": dart,
        "Physics": dart.Physics,
        "Throw": dart.Throw,
        "ALL_TASKS": tuple(("dart", task) for task in dart.SUITE),
    }
    globals().update(values)
    return values[name]


__all__ = [
    "ALL_TASKS",
    "BASE_POSITION",
    "CEILING",
    "FLOOR",
    "GRAVITY",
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
    "geometry",
    "get_model_and_assets",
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
    dart = importlib.import_module("dmc_dart.dart")
    if task_name not in dart.SUITE:
        raise ValueError(f"unknown task {task_name!r}; the dart domain has {sorted(dart.SUITE)}")
    task_kwargs = dict(task_kwargs or {})
    if environment_kwargs is not None:
        task_kwargs["environment_kwargs"] = environment_kwargs
    return dart.SUITE[task_name](**task_kwargs)
