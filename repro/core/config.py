"""Run configuration: TOML files, built-in configs, ``--set`` overrides, validation.

A configuration has eight sections (experiment, power, policy, skill, recording, reproduce,
calibration, domain);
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

from dmc_dart.variants import VARIANTS

INIT_RULES = ("nearest", "previous", "scratch")
SPLITS = ("train", "test")
SOLVED_BY = ("rollout", "policy")
UPDATE_RULES = ("feature", "feature_full", "identity")
TASK_SCALINGS = ("room", "standardize", "none")
SELECTIONS = ("uniform", "active")
THETA_STAR_POOLS = ("unused", "all")
REUSE_SOURCES = ("updates", "rollouts")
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


# The bounds of a field live on it, as its metadata; `RunConfig.validate` checks every field
# against its own in one loop (`_field_problem`), then the rules that tie fields together.


def _within(
    lo: float,
    hi: float,
    unit: str = "",
    *,
    open_lo: bool = False,
    open_hi: bool = False,
    may_be_empty: bool = False,
) -> dict[str, Any]:
    """Metadata: a number in [lo, hi] (``open_lo``/``open_hi``: that end excluded); for a list
    of integers, its largest element (and the list increasing, each element >= lo; empty only
    with ``may_be_empty``)."""
    return {"within": (lo, hi, unit, open_lo, open_hi), "may_be_empty": may_be_empty}


def _one_of(choices: Sequence[str]) -> dict[str, Any]:
    """Metadata: a string among `choices`."""
    return {"one_of": tuple(choices)}


def _names_among(choices: Sequence[str]) -> dict[str, Any]:
    """Metadata: a list of distinct names among `choices`."""
    return {"names_among": tuple(choices)}


def _field_problem(name: str, value: Any, meta: Any) -> str | None:
    """What is wrong with the value of field `name` by its own bounds (`meta`), or None."""
    if isinstance(value, float) and not math.isfinite(value):
        return f"{name} is not finite"
    if "one_of" in meta and value not in meta["one_of"]:
        return f"{name} must be one of {', '.join(meta['one_of'])}"
    allowed = meta.get("names_among")
    if allowed is not None and (
        not all(v in allowed for v in value) or len(set(value)) != len(value)
    ):
        return f"{name} must be distinct names among {', '.join(allowed)}, got {value!r}"
    if "within" not in meta:
        return None
    lo, hi, unit, open_lo, open_hi = meta["within"]
    if isinstance(value, list):
        if not value and meta.get("may_be_empty"):
            return None
        if not value or any(v < lo for v in value) or value != sorted(set(value)):
            return f"{name} must be increasing integers >= {lo:g}"
        value = max(value)
    above = lo < value if open_lo else lo <= value
    below = value < hi if open_hi else value <= hi
    if above and below:
        return None
    span = f"{'(' if open_lo else '['}{lo:g}, {hi:g}{')' if open_hi else ']'}"
    return f"{name} must be in {span}{unit}, got {value!r}"


@dataclass(frozen=True)
class ExperimentConfig:
    """What `repro run` does: which tasks, how each is initialised, when learning stops."""

    n_tasks: int = field(default=60, metadata=_within(1, 10_000))
    """Number of tasks (targets) drawn uniformly along the 10 m of walls and ceiling."""
    split: str = field(default="train", metadata=_one_of(SPLITS))
    """Task stream: "train" or "test" draw different targets from the same root seed."""
    init: str = field(default="nearest", metadata=_one_of(INIT_RULES))
    """Initial policy of each task after the first: "nearest" (the solution of the nearest
    previously solved target: the paper's 'initialize policies for subsequent targets with ones
    computed for previously sampled tasks'), "previous" (the last solved task's) or "scratch"
    (the default policy every time)."""
    threshold: float = field(
        default=0.05, metadata=_within(0, 10, " metres", open_lo=True, open_hi=True)
    )
    """Minimum performance threshold (m): a task is solved by the first rollout landing this
    close to its target (the paper's 5 cm)."""
    max_updates: int = field(default=100, metadata=_within(0, 10_000))
    """Give up on a task after this many policy updates."""
    solved_by: str = field(default="rollout", metadata=_one_of(SOLVED_BY))
    """When a task counts as solved: "rollout" (the paper's: the first rollout, perturbed or
    not, landing within the threshold; its parameters are the task's solution) or "policy" (the
    first batch whose unperturbed mean policy theta_k lands within the threshold; theta_k is the
    solution; needs power.include_mean)."""
    selection: str = field(default="uniform", metadata=_one_of(SELECTIONS))
    """Which task is learned next: "uniform" (the paper's: the targets in the order they were
    drawn uniformly along the surface) or "active" (repro.learning.selection: after each task, a
    Gaussian
    process of the distance before learning over the surface and an expected-improvement
    criterion pick the next target among ``active_candidates`` uniformly drawn ones)."""
    active_candidates: int = field(default=200, metadata=_within(1, 10_000))
    """Active selection: candidate targets (the first ones of the same uniform stream)."""
    active_initial: int = field(default=1, metadata=_within(1, 10_000))
    """Active selection: the first this many tasks are taken in uniform order (no model yet)."""


@dataclass(frozen=True)
class PowerConfig:
    """PoWER's settings (repro.learning.power)."""

    rollouts_per_update: int = field(default=20, metadata=_within(2, 1000))
    """Rollouts between policy updates (the paper: 20)."""
    n_best: int = field(default=10, metadata=_within(1, 10_000))
    """Importance sampler: the best rollouts of the task's whole history used in an update."""
    include_mean: bool = True
    """Rollout 0 of every batch is the unperturbed current policy."""
    sigma_lambda: float = field(default=0.02, metadata=_within(0, 1))
    """Exploration standard deviation of lambda (release phase)."""
    sigma_g: float = field(default=0.35, metadata=_within(0, 10, " rad"))
    """Exploration standard deviation of g (rad). The start policy's g = +1 throws left; right-wall
    targets need g < 0, so a small sigma_g makes them slow to reach."""
    sigma_w: float = field(default=5.0, metadata=_within(0, 1000))
    """Exploration standard deviation of each DMP weight."""
    update: str = field(default="feature", metadata=_one_of(UPDATE_RULES))
    """PoWER's update (repro.learning.power): "feature" (the diagonal of the paper's
    W(s, t) = phi phi^T / (phi^T Sigma phi) summed over the steps before each rollout's
    release, for the weights; lambda and g weighted 1), "feature_full" (the whole matrix, with
    a pseudo-inverse) or "identity" (W = I: the return-weighted average of the explored
    policies)."""


@dataclass(frozen=True)
class PolicyConfig:
    """The default (from scratch) policy: weights 0."""

    lambda0: float = field(default=0.5, metadata=_within(0, 1, open_lo=True))
    """Release phase of the default policy (release at 0.17 s)."""
    g0: float = field(default=1.0, metadata=_within(-10, 10, " rad"))
    """Goal angle (rad) of joint 2 of the default policy."""


@dataclass(frozen=True)
class SkillConfig:
    """How the parameterized skill reads its task inputs (repro.skill.estimator,
    repro.skill.fitting)."""

    task_scaling: str = field(default="room", metadata=_one_of(TASK_SCALINGS))
    """Task inputs (x, z) of the classifier and the SVRs: "room" (divided by the room's width
    and height, 4 m and 3 m, the same for every training set: a calibration, since the paper
    gives the SVR's gamma = 5 without units), "standardize" (z-scored over each training set)
    or "none" (metres)."""


@dataclass(frozen=True)
class RecordingConfig:
    """What goes into the MCAP file besides the per-rollout numbers."""

    trajectories: bool = True
    """Record every rollout's joint angles from t = 0 to release."""
    traj_stride: int = field(default=5, metadata=_within(1, 1000))
    """Record the joints every this many 2 ms steps (5: 100 Hz)."""


@dataclass(frozen=True)
class ReproduceConfig:
    """`repro reproduce`: the paper's experiments (section 6) on top of `repro run`."""

    n_test_tasks: int = field(default=15, metadata=_within(1, 1000))
    """Held-out tasks (the paper: 15), drawn from the "test" task stream of each seed."""
    train_sizes: list[int] = field(
        default_factory=lambda: [2, 3, 4, 5, 6, 8, 9, 10, 12, 15, 18, 20, 24, 27, 30],
        metadata=_within(2, 1000),
    )
    """Training-set sizes n: skills are fitted on the first n training tasks."""
    reuse_source: str = field(default="updates", metadata=_one_of(REUSE_SOURCES))
    """Trajectory reuse source for the "reuse" curves: "updates" or "rollouts"."""
    reuse_max_per_task: int = field(default=20, metadata=_within(1, 10_000))
    """At most this many reused samples per training task."""
    hindsight_max_per_task: int = field(default=20, metadata=_within(1, 10_000))
    """The "paper_hindsight" method: at most this many relabelled rollouts per solved training
    task (evenly spaced along the task's learning, the last ones always kept)."""
    improve_max_updates: int = field(default=100, metadata=_within(0, 10_000))
    """Cap on PoWER updates when learning a held-out task in figure 7: from the predicted policy
    and from scratch alike (the same cap, so the two counts are censored alike)."""
    theta_star: str = field(default="policy", metadata=_one_of(SOLVED_BY))
    """The known good solution theta* of a held-out task (figure 5): "policy" (PoWER's mean
    policy theta_k once it lands within the threshold itself) or "rollout" (the first
    exploration rollout within the threshold)."""
    theta_star_pool: str = field(default="unused", metadata=_one_of(THETA_STAR_POOLS))
    """Which training solutions theta* of a held-out task is warm-started from (the nearest
    solved one): "unused" (the training tasks with index >= max(train_sizes), which no
    evaluated skill is fitted on, so theta* does not inherit a training solution of the skill
    it scores; needs experiment.n_tasks > max(train_sizes)) or "all" (every training task: a
    held-out task near one of the first n then starts from a solution the skill at n was
    fitted on, which lowers its error; `repro ablation` shows by how much)."""
    methods: list[str] = field(
        default_factory=lambda: list(STUDY_METHOD_NAMES), metadata=_names_among(STUDY_METHOD_NAMES)
    )
    """Skill methods compared on the same held-out tasks (repro.skill.methods): "paper" and
    "paper_reuse" are the plain and reuse curves themselves; the others are extra evaluations
    (paper_hindsight: the paper's skill trained with every executed rollout relabelled with
    where its dart landed; nearest_neighbour, one_chart, gp, linear; creps: contextual REPS
    given the training rollouts PoWER spent on the first n tasks, at ``creps_sizes``)."""
    learning_curve_sizes: list[int] = field(
        default_factory=lambda: [2, 10, 30], metadata=_within(2, 1000, may_be_empty=True)
    )
    """Figure 7b's learning curves from the skill's prediction: at these n (those among
    ``train_sizes``), PoWER's learning of every held-out task of every seed from the plain
    skill's prediction is recorded (``predicted-s<seed>-n<n>.mcap``)."""
    creps_sizes: list[int] = field(
        default_factory=lambda: [2, 5, 10, 20, 30], metadata=_within(2, 1000, may_be_empty=True)
    )
    """The training-set sizes n at which the "creps" method is measured (those among
    ``train_sizes``; the largest of ``train_sizes`` if none is): C-REPS learns for as many
    rollouts as PoWER spent on the first n training tasks, one run per seed evaluated at each."""
    creps_extra_rollouts: list[int] = field(
        default_factory=lambda: [4000, 8000], metadata=_within(2, 10**6, may_be_empty=True)
    )
    """Budgets (rollouts) beyond the skill's, at which the "creps" run is also measured (those
    larger than the largest equal budget): whether more rollouts let C-REPS land as close. The
    run's length, the largest of them, is most of C-REPS's CPU time (REPORT.md states it per
    seed); the default keeps `make beyond` within its time."""
    creps_rollouts_per_update: int = field(default=400, metadata=_within(2, 100_000))
    """Rollouts per C-REPS update (each with its own target; `repro.learning.creps_dart`)."""
    compare_selection: bool = True
    """Also learn each seed's training tasks with ``experiment.selection = "active"`` and
    compare the paper's skill fitted on the first n of them with the uniform order."""
    structure_rules: list[str] = field(
        default_factory=lambda: list(INIT_RULES), metadata=_names_among(INIT_RULES)
    )
    """Initialisation rules whose training runs are learned (per seed, besides the one of
    ``experiment.init``, which every study makes) for the chart structure under each rule:
    figure 2 per rule and REPORT.md's structure table. [] learns none (`make demo`)."""


@dataclass(frozen=True)
class CalibrationConfig:
    """Which seeds and target calibrated a setting the paper does not give (`make calibrate`),
    so that the seeds a study reports can be kept apart from them."""

    param: str = "power.sigma_g"
    """The calibrated setting (section.key)."""
    first_seed: int = field(default=100, metadata=_within(0, MAX_SEED))
    """Root seeds first_seed .. first_seed + n_seeds - 1 were used to calibrate it."""
    n_seeds: int = field(default=20, metadata=_within(1, 1000))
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
class DomainConfig:
    """Which variant of the dart domain the run throws in (dmc_dart.variants)."""

    variant: str = field(default="default", metadata=_one_of(tuple(VARIANTS)))
    """"default" (the paper's domain) or "reach" (a release window: the dart leaves the hand by
    0.21 s, so a g > 0 swing reaches only the right side and a g < 0 swing only the left;
    `repro reach` measures it). Recorded with the config; the default is left out of a
    recording's config text, so recordings of the paper's domain are unchanged by the
    option."""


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
    domain: DomainConfig = field(default_factory=DomainConfig)

    def validate(self) -> RunConfig:
        """This config, checked: every field against its own bounds (its metadata), then the
        rules between fields; the first problem is raised as a one-line `ConfigError`."""
        for section in dataclasses.fields(self):
            sub = getattr(self, section.name)
            for f in dataclasses.fields(sub):
                name = f"{section.name}.{f.name}"
                problem = _field_problem(name, getattr(sub, f.name), f.metadata)
                if problem is not None:
                    raise ConfigError(f"invalid config: {problem}")
        for ok, message in self._rules_between_fields():
            if not ok:
                raise ConfigError(f"invalid config: {message}")
        return self

    def _rules_between_fields(self) -> list[tuple[bool, str]]:
        """`validate`'s (ok, message) checks that involve more than one field."""
        e, p, cal = self.experiment, self.power, self.calibration
        last_seed = cal.first_seed + cal.n_seeds - 1
        return [
            (
                e.solved_by != "policy" or p.include_mean,
                'experiment.solved_by = "policy" needs power.include_mean = true',
            ),
            (
                e.selection != "active" or e.active_candidates >= e.n_tasks,
                "experiment.active_candidates must be >= experiment.n_tasks",
            ),
            (
                self.reproduce.theta_star != "policy" or p.include_mean,
                'reproduce.theta_star = "policy" needs power.include_mean = true',
            ),
            (
                cal.param.count(".") == 1 and all(cal.param.split(".")),
                f"calibration.param must be section.key, got {cal.param!r}",
            ),
            (
                last_seed <= MAX_SEED,
                f"calibration.first_seed + n_seeds - 1 must be in [0, {MAX_SEED:g}], "
                f"got {last_seed!r}",
            ),
        ]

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
        """The resolved configuration as TOML text (what recordings carry).

        The [domain] section is written only for a variant other than the default: a run of
        the paper's domain records the same config text, hence the same bytes, as before the
        section existed (and reading a recording back gives the default variant either way).
        """
        lines = []
        for section in dataclasses.fields(self):
            if section.name == "domain" and self.domain == DomainConfig():
                continue
            lines.append(f"[{section.name}]")
            sub = getattr(self, section.name)
            for f in dataclasses.fields(sub):
                lines.append(f"{f.name} = {toml_value(getattr(sub, f.name))}")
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


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def builtin_names() -> list[str]:
    """Names of the configs shipped with the package."""
    folder = resources.files("repro") / "configs"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _coerce(name: str, value: Any, typ: type, meta: Any) -> Any:
    """`value` read for field `name` of type `typ` (a list of names when `meta` says so: the
    config's other lists hold integers)."""
    if typ is list and "names_among" in meta:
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
            sub[key] = _coerce(f"{name}.{key}", value, types[key], fields[key].metadata)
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


def config_from_toml(text: str, source: str) -> RunConfig:
    """The validated config of the TOML document ``text`` (from ``source``, named in the
    one-line ConfigError when it is not valid TOML or not a valid config)."""
    return from_dict(_parse_toml(text, source))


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
