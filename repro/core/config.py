"""Run configuration: TOML files, built-in configs, ``--set`` overrides, validation.

A configuration has seven sections (experiment, power, policy, skill, recording, reproduce,
calibration);
every key, its meaning and default is below (the defaults are the paper's protocol,
`configs/paper.toml` spells them out). Unknown sections or keys, values of the wrong type and
out-of-range values are refused with a one-line `ConfigError` before anything runs.

``--config`` takes a path to a TOML file or the name of a built-in config (``paper``,
``quick``, ``smoke``: files in repro/configs/, shipped with the package). ``--set key=value``
overrides one value, e.g. ``--set experiment.n_tasks=10 --set power.sigma_w=10``; the value is
read as a TOML value (``true``, ``3``, ``0.5``, ``"nearest"``; bare words are taken as strings).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

INIT_RULES = ("nearest", "previous", "scratch")
SPLITS = ("train", "test")
SOLVED_BY = ("rollout", "policy")
UPDATE_RULES = ("feature", "feature_full", "identity")
TASK_SCALINGS = ("room", "standardize", "none")
SELECTIONS = ("uniform", "active")
THETA_STAR_POOLS = ("unused", "all")
MAX_SEED = 2**63 - 1
"""The largest root seed (`repro run --seed`, a study's ``--first-seed`` + ``--seeds`` - 1)."""
#: Skill methods `repro reproduce` can compare (repro.skill.methods; `repro fit --method`).
METHOD_NAMES = (
    "paper",
    "paper_reuse",
    "paper_hindsight",
    "nearest_neighbour",
    "one_chart",
    "gp",
    "linear",
)
#: Methods `reproduce.methods` can list: the skill methods, and "creps" (contextual REPS,
#: `repro.study.creps_eval`: one task-conditioned policy learned from rollouts, no per-task
#: solutions and no regression).
STUDY_METHOD_NAMES = (*METHOD_NAMES, "creps")


class ConfigError(ValueError):
    """A configuration that cannot be used (one line naming the problem)."""


@dataclass(frozen=True)
class ExperimentConfig:
    """What `repro run` does: which tasks, how each is initialised, when learning stops."""

    n_tasks: int = 60
    """Number of tasks (targets) drawn uniformly along the 10 m of walls and ceiling."""
    split: str = "train"
    """Task stream: "train" or "test" draw different targets from the same root seed."""
    init: str = "nearest"
    """Initial policy of each task after the first: "nearest" (the solution of the nearest
    previously solved target: the paper's 'initialize policies for subsequent targets with ones
    computed for previously sampled tasks'), "previous" (the last solved task's) or "scratch"
    (the default policy every time)."""
    threshold: float = 0.05
    """Minimum performance threshold (m): a task is solved by the first rollout landing this
    close to its target (the paper's 5 cm)."""
    max_updates: int = 100
    """Give up on a task after this many policy updates."""
    solved_by: str = "rollout"
    """When a task counts as solved: "rollout" (the paper's: the first rollout, perturbed or
    not, landing within the threshold; its parameters are the task's solution) or "policy" (the
    first batch whose unperturbed mean policy theta_k lands within the threshold; theta_k is the
    solution; needs power.include_mean)."""
    selection: str = "uniform"
    """Which task is learned next: "uniform" (the paper's: the targets in the order they were
    drawn uniformly along the surface) or "active" (repro.learning.selection: after each task, a
    Gaussian
    process of the distance before learning over the surface and an expected-improvement
    criterion pick the next target among ``active_candidates`` uniformly drawn ones)."""
    active_candidates: int = 200
    """Active selection: candidate targets (the first ones of the same uniform stream)."""
    active_initial: int = 1
    """Active selection: the first this many tasks are taken in uniform order (no model yet)."""


@dataclass(frozen=True)
class PowerConfig:
    """PoWER's settings (repro.learning.power)."""

    rollouts_per_update: int = 20
    """Rollouts between policy updates (the paper: 20)."""
    n_best: int = 10
    """Importance sampler: the best rollouts of the task's whole history used in an update."""
    include_mean: bool = True
    """Rollout 0 of every batch is the unperturbed current policy."""
    sigma_lambda: float = 0.02
    """Exploration standard deviation of lambda (release phase)."""
    sigma_g: float = 0.35
    """Exploration standard deviation of g (rad). The start policy's g = +1 throws left; right-wall
    targets need g < 0, so a small sigma_g makes them slow to reach."""
    sigma_w: float = 5.0
    """Exploration standard deviation of each DMP weight."""
    update: str = "feature"
    """PoWER's update (repro.learning.power): "feature" (the diagonal of the paper's
    W(s, t) = phi phi^T / (phi^T Sigma phi) summed over the steps before each rollout's
    release, for the weights; lambda and g weighted 1), "feature_full" (the whole matrix, with
    a pseudo-inverse) or "identity" (W = I: the return-weighted average of the explored
    policies)."""


@dataclass(frozen=True)
class PolicyConfig:
    """The default (from scratch) policy: weights 0."""

    lambda0: float = 0.5
    """Release phase of the default policy (release at 0.17 s)."""
    g0: float = 1.0
    """Goal angle (rad) of joint 2 of the default policy."""


@dataclass(frozen=True)
class SkillConfig:
    """How the parameterized skill reads its task inputs (repro.skill.estimator,
    repro.skill.fitting)."""

    task_scaling: str = "room"
    """Task inputs (x, z) of the classifier and the SVRs: "room" (divided by the room's width
    and height, 4 m and 3 m, the same for every training set: a calibration, since the paper
    gives the SVR's gamma = 5 without units), "standardize" (z-scored over each training set)
    or "none" (metres)."""


@dataclass(frozen=True)
class RecordingConfig:
    """What goes into the MCAP file besides the per-rollout numbers."""

    trajectories: bool = True
    """Record every rollout's joint angles from t = 0 to release."""
    traj_stride: int = 5
    """Record the joints every this many 2 ms steps (5: 100 Hz)."""


@dataclass(frozen=True)
class ReproduceConfig:
    """`repro reproduce`: the paper's experiments (section 6) on top of `repro run`."""

    n_test_tasks: int = 15
    """Held-out tasks (the paper: 15), drawn from the "test" task stream of each seed."""
    train_sizes: list[int] = field(
        default_factory=lambda: [2, 3, 4, 5, 6, 8, 9, 10, 12, 15, 18, 20, 24, 27, 30]
    )
    """Training-set sizes n: skills are fitted on the first n training tasks."""
    reuse_source: str = "updates"
    """Trajectory reuse source for the "reuse" curves: "updates" or "rollouts"."""
    reuse_max_per_task: int = 20
    """At most this many reused samples per training task."""
    hindsight_max_per_task: int = 20
    """The "paper_hindsight" method: at most this many relabelled rollouts per solved training
    task (evenly spaced along the task's learning, the last ones always kept)."""
    improve_max_updates: int = 100
    """Cap on PoWER updates when learning a held-out task in figure 7: from the predicted policy
    and from scratch alike (the same cap, so the two counts are censored alike)."""
    theta_star: str = "policy"
    """The known good solution theta* of a held-out task (figure 5): "policy" (PoWER's mean
    policy theta_k once it lands within the threshold itself) or "rollout" (the first
    exploration rollout within the threshold)."""
    theta_star_pool: str = "unused"
    """Which training solutions theta* of a held-out task is warm-started from (the nearest
    solved one): "unused" (the training tasks with index >= max(train_sizes), which no
    evaluated skill is fitted on, so theta* does not inherit a training solution of the skill
    it scores; needs experiment.n_tasks > max(train_sizes)) or "all" (every training task: a
    held-out task near one of the first n then starts from a solution the skill at n was
    fitted on, which lowers its error; `repro ablation` shows by how much)."""
    methods: list[str] = field(default_factory=lambda: list(STUDY_METHOD_NAMES))
    """Skill methods compared on the same held-out tasks (repro.skill.methods): "paper" and
    "paper_reuse" are the plain and reuse curves themselves; the others are extra evaluations
    (paper_hindsight: the paper's skill trained with every executed rollout relabelled with
    where its dart landed; nearest_neighbour, one_chart, gp, linear; creps: contextual REPS
    given the training rollouts PoWER spent on the first n tasks, at ``creps_sizes``)."""
    learning_curve_sizes: list[int] = field(default_factory=lambda: [2, 10, 30])
    """Figure 7b's learning curves from the skill's prediction: at these n (those among
    ``train_sizes``), PoWER's learning of every held-out task of every seed from the plain
    skill's prediction is recorded (``predicted-s<seed>-n<n>.mcap``)."""
    creps_sizes: list[int] = field(default_factory=lambda: [2, 5, 10, 20, 30])
    """The training-set sizes n at which the "creps" method is measured (those among
    ``train_sizes``; the largest of ``train_sizes`` if none is): C-REPS learns for as many
    rollouts as PoWER spent on the first n training tasks, one run per seed evaluated at each."""
    creps_extra_rollouts: list[int] = field(default_factory=lambda: [4000, 8000])
    """Budgets (rollouts) beyond the skill's, at which the "creps" run is also measured (those
    larger than the largest equal budget): whether more rollouts let C-REPS land as close. The
    run's length, the largest of them, is most of C-REPS's CPU time (REPORT.md states it per
    seed); the default keeps `make beyond` within its time."""
    creps_rollouts_per_update: int = 400
    """Rollouts per C-REPS update (each with its own target; `repro.learning.creps_dart`)."""
    compare_selection: bool = True
    """Also learn each seed's training tasks with ``experiment.selection = "active"`` and
    compare the paper's skill fitted on the first n of them with the uniform order."""
    structure_rules: list[str] = field(default_factory=lambda: list(INIT_RULES))
    """Initialisation rules whose training runs are learned (per seed, besides the one of
    ``experiment.init``, which every study makes) for the chart structure under each rule:
    figure 2 per rule and REPORT.md's structure table. [] learns none (`make demo`)."""


@dataclass(frozen=True)
class CalibrationConfig:
    """Which seeds and target calibrated a setting the paper does not give (`make calibrate`),
    so that the seeds a study reports can be kept apart from them."""

    param: str = "power.sigma_g"
    """The calibrated setting (section.key)."""
    first_seed: int = 100
    """Root seeds first_seed .. first_seed + n_seeds - 1 were used to calibrate it."""
    n_seeds: int = 20
    """Number of calibration seeds."""
    target: float = 22.0
    """The paper's value it was calibrated to (mean PoWER updates from scratch on the held-out
    tasks: the paper's 22)."""
    disjoint: bool = True
    """A study (`repro reproduce`, `sweep`, `ablation`) refuses seeds among the calibration
    seeds: numbers measured on the seeds a value was tuned on are in-sample."""

    @property
    def seeds(self) -> list[int]:
        """The calibration seeds, first_seed .. first_seed + n_seeds - 1."""
        return list(range(self.first_seed, self.first_seed + self.n_seeds))


@dataclass(frozen=True)
class RunConfig:
    """A whole run's configuration."""

    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    power: PowerConfig = field(default_factory=PowerConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    skill: SkillConfig = field(default_factory=SkillConfig)
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    reproduce: ReproduceConfig = field(default_factory=ReproduceConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)

    def validate(self) -> RunConfig:
        e, p, r = self.experiment, self.power, self.recording
        checks = [
            (e.n_tasks >= 1, "experiment.n_tasks must be >= 1"),
            (e.split in SPLITS, f"experiment.split must be one of {', '.join(SPLITS)}"),
            (e.init in INIT_RULES, f"experiment.init must be one of {', '.join(INIT_RULES)}"),
            (0 < e.threshold < 10, "experiment.threshold must be in (0, 10) metres"),
            (e.max_updates >= 0, "experiment.max_updates must be >= 0"),
            (
                e.solved_by in SOLVED_BY,
                f"experiment.solved_by must be one of {', '.join(SOLVED_BY)}",
            ),
            (
                e.solved_by != "policy" or p.include_mean,
                'experiment.solved_by = "policy" needs power.include_mean = true',
            ),
            (
                e.selection in SELECTIONS,
                f"experiment.selection must be one of {', '.join(SELECTIONS)}",
            ),
            (
                e.selection != "active" or e.active_candidates >= e.n_tasks,
                "experiment.active_candidates must be >= experiment.n_tasks",
            ),
            (
                all(m in STUDY_METHOD_NAMES for m in self.reproduce.methods)
                and len(set(self.reproduce.methods)) == len(self.reproduce.methods),
                "reproduce.methods must be distinct names among "
                + ", ".join(STUDY_METHOD_NAMES)
                + f", got {self.reproduce.methods!r}",
            ),
            (p.update in UPDATE_RULES, f"power.update must be one of {', '.join(UPDATE_RULES)}"),
            (
                self.skill.task_scaling in TASK_SCALINGS,
                f"skill.task_scaling must be one of {', '.join(TASK_SCALINGS)}",
            ),
            (
                self.reproduce.theta_star in SOLVED_BY,
                f"reproduce.theta_star must be one of {', '.join(SOLVED_BY)}",
            ),
            (
                self.reproduce.theta_star != "policy" or p.include_mean,
                'reproduce.theta_star = "policy" needs power.include_mean = true',
            ),
            (p.rollouts_per_update >= 2, "power.rollouts_per_update must be >= 2"),
            (p.n_best >= 1, "power.n_best must be >= 1"),
            (min(p.sigma_lambda, p.sigma_g, p.sigma_w) >= 0, "power.sigma_* must be >= 0"),
            (0 < self.policy.lambda0 <= 1, "policy.lambda0 must be in (0, 1]"),
            (r.traj_stride >= 1, "recording.traj_stride must be >= 1"),
            (self.reproduce.n_test_tasks >= 1, "reproduce.n_test_tasks must be >= 1"),
            (
                len(self.reproduce.train_sizes) >= 1
                and all(n >= 2 for n in self.reproduce.train_sizes)
                and self.reproduce.train_sizes == sorted(set(self.reproduce.train_sizes)),
                "reproduce.train_sizes must be increasing integers >= 2",
            ),
            (
                self.reproduce.reuse_source in ("updates", "rollouts"),
                "reproduce.reuse_source must be updates or rollouts",
            ),
            (self.reproduce.reuse_max_per_task >= 1, "reproduce.reuse_max_per_task must be >= 1"),
            (self.reproduce.improve_max_updates >= 0, "reproduce.improve_max_updates >= 0"),
            *self._pool_and_calibration_checks(),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(f"invalid config: {message}")
        self._check_bounds()
        for section in dataclasses.fields(self):
            for f in dataclasses.fields(getattr(self, section.name)):
                v = getattr(getattr(self, section.name), f.name)
                if isinstance(v, float) and not math.isfinite(v):
                    raise ConfigError(f"invalid config: {section.name}.{f.name} is not finite")
        return self

    def _pool_and_calibration_checks(self) -> list[tuple[bool, str]]:
        """`validate`'s (ok, message) checks of reproduce.structure_rules,
        reproduce.theta_star_pool and [calibration]."""
        param = self.calibration.param
        return [
            (
                all(r in INIT_RULES for r in self.reproduce.structure_rules)
                and len(set(self.reproduce.structure_rules)) == len(self.reproduce.structure_rules),
                "reproduce.structure_rules must be distinct names among "
                + ", ".join(INIT_RULES)
                + f", got {self.reproduce.structure_rules!r}",
            ),
            (
                self.reproduce.theta_star_pool in THETA_STAR_POOLS,
                f"reproduce.theta_star_pool must be one of {', '.join(THETA_STAR_POOLS)}",
            ),
            (
                param.count(".") == 1 and all(param.split(".")),
                f"calibration.param must be section.key, got {param!r}",
            ),
        ]

    def _check_bounds(self) -> None:
        """Upper (and lower) bounds that fit the domain and the machine: refused before
        anything is allocated, with the allowed range in the message."""
        e, p, r, q = self.experiment, self.power, self.recording, self.reproduce
        bounds = [
            ("experiment.n_tasks", e.n_tasks, 1, 10_000, ""),
            ("experiment.max_updates", e.max_updates, 0, 10_000, ""),
            ("experiment.active_candidates", e.active_candidates, 1, 10_000, ""),
            ("experiment.active_initial", e.active_initial, 1, 10_000, ""),
            ("power.rollouts_per_update", p.rollouts_per_update, 2, 1000, ""),
            ("power.n_best", p.n_best, 1, 10_000, ""),
            ("power.sigma_lambda", p.sigma_lambda, 0, 1, ""),
            ("power.sigma_g", p.sigma_g, 0, 10, " rad"),
            ("power.sigma_w", p.sigma_w, 0, 1000, ""),
            ("policy.g0", self.policy.g0, -10, 10, " rad"),
            ("recording.traj_stride", r.traj_stride, 1, 1000, ""),
            ("reproduce.n_test_tasks", q.n_test_tasks, 1, 1000, ""),
            ("reproduce.train_sizes", max(q.train_sizes, default=2), 2, 1000, ""),
            ("reproduce.reuse_max_per_task", q.reuse_max_per_task, 1, 10_000, ""),
            ("reproduce.hindsight_max_per_task", q.hindsight_max_per_task, 1, 10_000, ""),
            ("reproduce.learning_curve_sizes", max(q.learning_curve_sizes, default=2), 2, 1000, ""),
            ("reproduce.creps_sizes", max(q.creps_sizes, default=2), 2, 1000, ""),
            (
                "reproduce.creps_extra_rollouts",
                max(q.creps_extra_rollouts, default=2),
                2,
                10**6,
                "",
            ),
            ("reproduce.creps_rollouts_per_update", q.creps_rollouts_per_update, 2, 100_000, ""),
            ("reproduce.improve_max_updates", q.improve_max_updates, 0, 10_000, ""),
            ("calibration.first_seed", self.calibration.first_seed, 0, MAX_SEED, ""),
            ("calibration.n_seeds", self.calibration.n_seeds, 1, 1000, ""),
            (
                "calibration.first_seed + n_seeds - 1",
                self.calibration.first_seed + self.calibration.n_seeds - 1,
                0,
                MAX_SEED,
                "",
            ),
        ]
        for name, value, lo, hi, unit in bounds:
            if not lo <= value <= hi:
                raise ConfigError(
                    f"invalid config: {name} must be in [{lo:g}, {hi:g}]{unit}, got {value!r}"
                )

    def check_study(self, seeds: Sequence[int]) -> RunConfig:
        """What a section-6 study of these root seeds needs beyond `validate` (which any
        `repro run` config passes): raises `ConfigError` (one line) when

        - ``calibration.disjoint`` and a seed is among the calibration seeds;
        - ``reproduce.theta_star_pool = "unused"`` leaves no training task outside every
          evaluated training set (experiment.n_tasks <= max(train_sizes)).
        """
        q, cal = self.reproduce, self.calibration
        overlap = sorted(set(seeds) & set(cal.seeds))
        if cal.disjoint and overlap:
            raise ConfigError(
                f"seeds {_span(overlap)} are calibration seeds ({cal.param} was calibrated on "
                f"seeds {_span(cal.seeds)}): choose other seeds with --first-seed, or --set "
                "calibration.disjoint=false"
            )
        if q.theta_star_pool == "unused" and self.experiment.n_tasks <= max(q.train_sizes):
            raise ConfigError(
                'invalid config: reproduce.theta_star_pool = "unused" needs experiment.n_tasks '
                f"({self.experiment.n_tasks}) > max(reproduce.train_sizes) "
                f"({max(q.train_sizes)}): no training task is left to warm-start theta* from"
            )
        return self

    def to_toml(self) -> str:
        """The resolved configuration as TOML text (what recordings carry)."""
        lines = []
        for section in dataclasses.fields(self):
            lines.append(f"[{section.name}]")
            sub = getattr(self, section.name)
            for f in dataclasses.fields(sub):
                lines.append(f"{f.name} = {_toml_value(getattr(sub, f.name))}")
            lines.append("")
        return "\n".join(lines)


def _span(seeds: Sequence[int]) -> str:
    """``3`` or ``100-119`` (a sorted run of seeds; ``a, b, ...`` when not consecutive)."""
    s = sorted(seeds)
    if len(s) == 1:
        return str(s[0])
    if s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}-{s[-1]}"
    return ", ".join(str(x) for x in s[:5]) + (", ..." if len(s) > 5 else "")


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def builtin_names() -> list[str]:
    """Names of the configs shipped with the package."""
    folder = resources.files("repro") / "configs"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


_NAME_LISTS = {("reproduce", "methods"), ("reproduce", "structure_rules")}
"""The config's lists of names (strings); its other lists hold integers."""


def _coerce(section: str, key: str, value: Any, typ: type) -> Any:
    name = f"{section}.{key}"
    if typ is list and (section, key) in _NAME_LISTS:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"invalid config: {name} must be a list of names, got {value!r}")
        return list(value)
    if typ is list:
        if not isinstance(value, list) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            raise ConfigError(f"invalid config: {name} must be a list of integers, got {value!r}")
        return list(value)
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"invalid config: {name} must be true or false, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"invalid config: {name} must be an integer, got {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"invalid config: {name} must be a number, got {value!r}")
        try:
            return float(value)
        except OverflowError:  # an integer beyond a float's range (about 1.8e308)
            digits = int(math.log10(abs(value))) + 1
            raise ConfigError(
                f"invalid config: {name} is out of range, got an integer of {digits} digits"
            ) from None
    if not isinstance(value, str):
        raise ConfigError(f"invalid config: {name} must be a string, got {value!r}")
    return value


def from_dict(data: dict) -> RunConfig:
    """A validated RunConfig from nested dicts (unknown keys refused)."""
    sections = {f.name: f for f in dataclasses.fields(RunConfig)}
    kwargs = {}
    for name, values in data.items():
        if name not in sections:
            raise ConfigError(
                f"invalid config: unknown section [{name}] (known: {', '.join(sections)})"
            )
        if not isinstance(values, dict):
            raise ConfigError(f"invalid config: [{name}] must be a table")
        cls = sections[name].default_factory()  # type: ignore[misc,operator]
        fields = {f.name: f for f in dataclasses.fields(cls)}
        types = {f.name: type(getattr(cls, f.name)) for f in fields.values()}
        sub = {}
        for key, value in values.items():
            if key not in fields:
                raise ConfigError(
                    f"invalid config: unknown key {name}.{key} (known: {', '.join(fields)})"
                )
            sub[key] = _coerce(name, key, value, types[key])
        kwargs[name] = dataclasses.replace(cls, **sub)
    return RunConfig(**kwargs).validate()


def _parse_value(key: str, text: str) -> Any:
    """The value of ``--set key=text`` (not TOML: the text itself, a bare word)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise ConfigError(f"--set {key}: the value is nested too deeply") from None
    except ValueError:  # an integer of more digits than Python converts
        raise ConfigError(f"--set {key}: {_TOO_LONG}") from None


_TOO_LONG = f"an integer of more than {sys.get_int_max_str_digits()} digits"


def _read_config_file(path: Path) -> str:
    """The text of the config file ``path``; refuses what is not a readable UTF-8 regular file
    (a directory, a device such as /dev/zero, a FIFO: reading one could block or never end)."""
    if not path.exists():
        raise ConfigError(f"config file {path} does not exist")
    if path.is_dir():
        raise ConfigError(f"config file {path} is a directory")
    if not path.is_file():
        raise ConfigError(f"config file {path} is not a regular file (a device or a pipe)")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"config file {path} is not a text file (not UTF-8 at byte {exc.start})"
        ) from None


def _parse_toml(text: str, source: str) -> dict:
    """The TOML document ``text`` of the config ``source``, or a one-line ConfigError."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config {source} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"config {source}: arrays or tables nested too deeply") from None
    except ValueError:  # an integer of more digits than Python converts
        raise ConfigError(f"config {source}: {_TOO_LONG}") from None


def load_config(source: str | None = None, overrides: tuple[str, ...] = ()) -> RunConfig:
    """Loads a config from a path or built-in name (None: the paper's) and applies overrides."""
    source = source or "paper"
    path = Path(source)
    if path.suffix == ".toml" or path.exists() or path.is_symlink():
        text = _read_config_file(path)
    elif source in builtin_names():
        text = (resources.files("repro") / "configs" / f"{source}.toml").read_text()
    else:
        raise ConfigError(
            f"no config file or built-in config named {source!r} "
            f"(built-in: {', '.join(builtin_names())})"
        )
    data = _parse_toml(text, source)
    for item in overrides:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ConfigError(f"--set takes section.key=value, got {item!r}")
        key, value = item.split("=", 1)
        section, name = key.strip().split(".", 1)
        data.setdefault(section, {})
        if not isinstance(data[section], dict):
            raise ConfigError(f"invalid config: [{section}] must be a table")
        data[section][name] = _parse_value(key.strip(), value.strip())
    return from_dict(data)
