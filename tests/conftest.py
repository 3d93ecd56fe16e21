"""Shared test set-up: physics only, no rendering back-end."""

import os

os.environ.setdefault("MUJOCO_GL", "disable")
