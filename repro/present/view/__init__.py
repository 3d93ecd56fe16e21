"""Rerun views of a recording: replay the throws, PoWER's progress, the charts and the skill.

`write_view` reads a recording (MCAP, see docs/RECORDING.md), takes the analysis computed on it
(`repro.skill.analysis`: the charts of its solved tasks and, with a fitted skill, the skill's
predicted throws) and writes a Rerun ``.rrd`` file with a default blueprint; `spawn_viewer`,
`serve_web` and `screenshot` open it. The ``.rrd`` is a derived view, rebuilt from the
recording at any time (``.rrd`` files have no cross-version guarantee; the MCAP file is the
archive). docs/RECORDING.md lists every entity path, timeline and what it shows; this docstring
explains how the package is built and why.

The package draws what the analysis computed; it does not fit charts or simulate throws. It may
import dmc_dart (the room, the arm's geometry), repro.core, repro.learning.dmp (parameter
names), repro.recording and repro.skill.analysis (the result types it is handed), and never
repro.learning.engine or repro.skill.charts (tests/test_architecture.py checks it).

Modules, one concern each
-------------------------
* `~repro.present.view.style`: timeline names, sizes, colours, small naming helpers.
* `~repro.present.view.data`: a recording prepared for drawing (completed tasks, final-policy
  rollouts, colours, flight times); `select_animated`.
* `~repro.present.view.log`: the Rerun stream wrapper and shared drawing helpers.
* `~repro.present.view.scene`: the room, target boards, every rollout's still, the finals.
* `~repro.present.view.film`: the replay film on ``replay_time``.
* `~repro.present.view.plots`: progress and policy time series, `policy_pca`.
* `~repro.present.view.manifold`: the charts (ISOMAP, task space, parameter plots), the skill.
* `~repro.present.view.blueprint`: the default layout.
* `~repro.present.view.write`: `write_view`, the description, `ViewSummary`.
* `~repro.present.view.live`: `LiveView`, a run drawn task by task on a stream to a viewer as
  it learns (`repro run --spawn` / ``--connect URL``), with the same parts as `write_view`.
* `~repro.present.view.rrd`: `read_rrd`, `rrd_digest`.
* `~repro.present.view.viewer`: `spawn_viewer`, `spawn_live_viewer`, `serve_web`, `screenshot`,
  `rerun_executable`.

What is shown
-------------
* ``description``: a Markdown summary of the run and how to navigate the file.
* ``world/...``: the room (walls, ceiling, floor), every task's target board, and for every
  recorded rollout a still (the arm at release, the hand's path up to release, the dart's
  flight, the hit); the hit points of all rollouts; an animated replay of selected rollouts
  (arm, dart and flight over simulated time).
* ``progress/...``, ``tasks/...``: distance and return of every rollout, best distance so far
  and mean return of every update, updates (also as bars against the task) and best
  distance of every task.
* ``policy/...``: the mean policy theta_k of every update (lambda, g and a few weights), and
  each task's path through parameter space in the first two principal components of all
  theta_k (`policy_pca`).
* Misses read at a glance: hits are crosses (targets circles), target-to-hit segments magenta.
* ``manifold/...``: the solved tasks' final policies in their per-chart ISOMAP embeddings, the
  tasks in task space coloured by chart (with the skill's classifier regions), the policy
  parameters against the target angle (with the skill's predicted curves).
* ``skill/...`` (with a skill): a sweep of targets along the surface, the skill's predicted
  throw for each (simulated by `repro.skill.analysis.skill_sweep`), and where it lands.

Timelines
---------
* ``rollout`` (sequence, the global rollout index): the master timeline. Every per-rollout
  entity is on it, and every per-update and per-task row too (at the update's / task's last
  rollout), so every plot and the still of any rollout can be scrubbed to on one axis.
* ``update`` (sequence, the global update index 0, 1, 2, ... over the whole run): the
  per-update rows again, one value per step.
* ``task`` (sequence, the task id): the per-task rows, every plot row again at its task, and
  ``world/final/**`` (each solved task's final throw, solved tasks only). The viewer opens on
  it, following, i.e. at its end: the Overview shows the last solved task's final throw
  (Rerun 0.41's blueprint has no way to place the cursor on ``rollout``).
* ``replay_time`` (duration, seconds): a film of the animated rollouts one after the other,
  each in its own time slot (swing to release, flight to the hit, a short hold), then the skill
  sweep's throws. One global duration timeline (rather than one ``sim_time`` restarting at 0
  for every rollout) keeps rollouts from overlapping: on a shared ``sim_time`` axis Rerun's
  latest-at query would mix frames of different rollouts.
Entities of one timeline are invisible on the others (Rerun shows data only on the timelines
it was logged with, plus static data), so the ``world`` view shows stills on ``rollout`` and
the film on ``replay_time``.

Choices
-------
* **Volume.** A paper-size run has thousands to tens of thousands of rollouts; animating every
  one (50 frames a second of simulated time, swing plus flight, about 40 frames a throw)
  would take hundreds of thousands to millions of rows. By default
  (``animate="default"``) the film holds, for every task, each update's rollout 0 (PoWER's
  mean policy theta_k when ``power.include_mean`` is on) and the rollout of the task's final
  policy (the solving throw, or the best one), plus every rollout of ``task`` when given.
  ``"final"``: only the final-policy rollouts (+ ``task``); ``"all"``: every rollout;
  ``"none"``: no film (+ ``task``). Every rollout still gets its still and its hit point.
* **Up is up.** Rerun's 2-D view has y pointing down. Positions are logged in the room's true
  (x, z) metres and the roots ``world``, ``skill``, ``manifold/task_space`` and
  ``manifold/params`` carry a static ``Transform3D(scale=(1, -1, 1))``: z points up on screen
  and the logged data (what the selection panel shows) keeps the true coordinates.
* **Colours.** A task's colour encodes where its target is: the turbo colour map over the
  surface coordinate u in [0, 10] m (left wall bottom = dark blue, ceiling = green/yellow,
  right wall bottom = dark red); the target board, the throws, the hit points and the task's
  curves in every plot share it. Charts use a categorical palette (chart 0 blue, 1 orange,
  2 green, ...).
* **Charts.** The charts shown are found on this recording's solved tasks by
  `repro.skill.analysis.solved_charts` (`repro.skill.fitting.solution_charts`, the analysis
  `repro fit` and the report use, with the recording's own exploration widths) and handed to
  `write_view`. With a skill, `repro.skill.analysis.skill_sweep`
  matches its own chart indices (classifier regions, predicted curves, sweep) to those charts
  by the best one-to-one overlap on the recorded targets, so equal colours mean the same family.
* **Parameter plots.** Rerun's 2-D view has equal axis scales and no axis ticks, so each
  parameter (x: the target angle in radians, `dmc_dart.target_angle`) is scaled into a box
  about half as high as it is wide; three labelled grid lines give the true values, and
  hovering a point shows its task and value.
* **Reproducible content.** Wall-clock log time and log ticks are disabled, recording
  properties are not sent, and the recording id is derived from the recording's content:
  the same recording and analysis give the same decoded ``.rrd`` content (`rrd_digest`). The
  blueprint's view ids are random (Rerun draws them), so the digest covers the recording store
  only.
* **Interrupted runs.** A truncated (interrupted) recording is viewed up to its last completed
  task, with a warning (`ViewSummary.warnings`, also in the description): the unfinished
  task has no /task message, hence no target, and is left out. A file that is not a
  readable recording raises `repro.recording.RecordingError` (a ValueError) with one line.
* **Pure helpers, I/O at the edge.** `forward_kinematics`, `flight_path`, `select_animated`,
  `policy_pca` and the film's frames take and return arrays; the drawing functions log through
  one `ViewLog` that `write_view` opens.
"""

from __future__ import annotations

from dmc_dart.geometry import ArmGeometry, arm_geometry, flight_path, forward_kinematics
from repro.learning.dmp import param_index
from repro.present.view.data import ViewWarning, select_animated
from repro.present.view.live import LiveView, check_grpc_url
from repro.present.view.plots import policy_pca
from repro.present.view.rrd import RrdEntity, read_rrd, rrd_digest
from repro.present.view.style import (
    ANIMATE_CHOICES,
    DEFAULT_PARAMS,
    TIMELINE_REPLAY,
    TIMELINE_ROLLOUT,
    TIMELINE_TASK,
    TIMELINE_UPDATE,
)
from repro.present.view.viewer import (
    NO_DISPLAY,
    ViewerError,
    WebViewer,
    display_available,
    rerun_executable,
    screenshot,
    serve_web,
    spawn_live_viewer,
    spawn_viewer,
)
from repro.present.view.web import web_screenshot
from repro.present.view.write import ViewSummary, write_view

__all__ = [
    "ANIMATE_CHOICES",
    "DEFAULT_PARAMS",
    "NO_DISPLAY",
    "TIMELINE_REPLAY",
    "TIMELINE_ROLLOUT",
    "TIMELINE_TASK",
    "TIMELINE_UPDATE",
    "ArmGeometry",
    "LiveView",
    "RrdEntity",
    "ViewSummary",
    "ViewWarning",
    "ViewerError",
    "WebViewer",
    "arm_geometry",
    "check_grpc_url",
    "display_available",
    "flight_path",
    "forward_kinematics",
    "param_index",
    "policy_pca",
    "read_rrd",
    "rerun_executable",
    "rrd_digest",
    "screenshot",
    "select_animated",
    "serve_web",
    "spawn_live_viewer",
    "spawn_viewer",
    "web_screenshot",
    "write_view",
]
