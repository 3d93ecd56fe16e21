"""Run configuration (issue 3)."""

import hypothesis.strategies as st
import pytest
from hypothesis import given

from repro.core.config import INIT_RULES, UPDATE_RULES, ConfigError, builtin_names, load_config


def test_builtin_configs_load_and_default_is_paper():
    assert {"paper", "quick", "smoke"} <= set(builtin_names())
    paper = load_config(None)
    assert paper == load_config("paper") == load_config("configs/paper.toml")
    assert paper.experiment.n_tasks == 60 and paper.power.rollouts_per_update == 20
    assert paper.experiment.threshold == 0.05 and paper.experiment.init == "nearest"


def test_overrides_and_round_trip(tmp_path):
    c = load_config("smoke", ("experiment.n_tasks=7", "power.sigma_w=5", "experiment.init=scratch"))
    assert c.experiment.n_tasks == 7 and c.power.sigma_w == 5.0 and c.experiment.init == "scratch"
    path = tmp_path / "c.toml"
    path.write_text(c.to_toml())
    assert load_config(str(path)) == c


def _number(lo: float, hi: float):
    """Floats in [lo, hi] and their override text (repr: what a user could type)."""
    return st.floats(lo, hi, allow_nan=False).map(repr)


#: override key -> the text of values a config accepts for it
_OVERRIDES = {
    "experiment.n_tasks": st.integers(1, 10_000).map(str),
    "experiment.max_updates": st.integers(0, 10_000).map(str),
    "experiment.threshold": _number(1e-6, 9.99),
    "experiment.init": st.sampled_from(INIT_RULES).map(lambda v: f'"{v}"'),
    "power.sigma_w": _number(0, 1000),
    "power.sigma_g": _number(0, 10),
    "power.sigma_lambda": _number(0, 1),
    "power.n_best": st.integers(1, 10_000).map(str),
    "power.update": st.sampled_from(UPDATE_RULES).map(lambda v: f'"{v}"'),
    "policy.g0": _number(-10, 10),
    "recording.trajectories": st.sampled_from(["true", "false"]),
    "reproduce.n_test_tasks": st.integers(1, 1000).map(str),
    "reproduce.train_sizes": st.lists(st.integers(2, 1000), min_size=1, max_size=5, unique=True)
    .map(sorted)
    .map(str),
}


@given(
    st.dictionaries(st.sampled_from(sorted(_OVERRIDES)), st.just(None), max_size=6).flatmap(
        lambda keys: st.fixed_dictionaries({k: _OVERRIDES[k] for k in keys})
    )
)
def test_any_overrides_round_trip_through_the_resolved_toml(tmp_path_factory, overrides):
    """Whatever values are set, the resolved TOML (what recordings carry) loads back to the
    same config, and every override reads back as the value set."""
    import tomllib

    items = tuple(f"{k}={v}" for k, v in overrides.items())
    c = load_config("smoke", items)
    path = tmp_path_factory.mktemp("toml") / "c.toml"
    path.write_text(c.to_toml())
    assert load_config(str(path)) == c
    resolved = tomllib.loads(c.to_toml())
    for key, text in overrides.items():
        section, name = key.split(".")
        assert resolved[section][name] == tomllib.loads(f"v = {text}")["v"], key


@pytest.mark.parametrize(
    "overrides,match",
    [
        (("experiment.nope=1",), "unknown key experiment.nope"),
        (("nosection.x=1",), r"unknown section \[nosection\]"),
        (("experiment.n_tasks=abc",), "must be an integer"),
        (("experiment.n_tasks=0",), r"n_tasks must be in \[1, 10000\], got 0"),
        (("experiment.init=random",), "init must be one of"),
        (("power.sigma_g=-1",), "sigma"),
        (("experiment.threshold=nan",), "not finite|threshold"),
        (("noequals",), "section.key=value"),
        (("recording.trajectories=3",), "true or false"),
        (('reproduce.structure_rules=["random"]',), "structure_rules must be distinct names"),
        (('reproduce.structure_rules=["scratch", "scratch"]',), "structure_rules must be dis"),
        (("reproduce.structure_rules=[1]",), "structure_rules must be a list of names"),
    ],
)
def test_bad_values_refused_in_one_line(overrides, match):
    with pytest.raises(ConfigError, match=match) as info:
        load_config("smoke", overrides)
    assert "\n" not in str(info.value)


def test_unknown_config_name_and_missing_file():
    with pytest.raises(ConfigError, match="built-in"):
        load_config("nonexistent")
    with pytest.raises(ConfigError, match="does not exist"):
        load_config("missing.toml")


def test_invalid_toml_is_one_line(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[experiment\nn_tasks = 3\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(str(p))


# Issue 12: every value has an upper bound that fits the domain and the machine.
ABSURD = [
    ("experiment.n_tasks=1000000000", r"experiment.n_tasks must be in \[1, 10000\]"),
    ("experiment.max_updates=100000000", r"experiment.max_updates must be in \[0, 10000\]"),
    ("power.rollouts_per_update=1000000000", r"rollouts_per_update must be in \[2, 1000\]"),
    ("power.n_best=1000000000", r"power.n_best must be in \[1, 10000\]"),
    ("recording.traj_stride=100000000000000000000", r"traj_stride must be in \[1, 1000\]"),
    ("power.sigma_w=1e308", r"power.sigma_w must be in \[0, 1000\]"),
    ("power.sigma_g=1e9", r"power.sigma_g must be in \[0, 10\] rad"),
    ("power.sigma_lambda=5", r"power.sigma_lambda must be in \[0, 1\]"),
    ("policy.g0=1e308", r"policy.g0 must be in \[-10, 10\] rad"),
    ("policy.g0=-1e308", r"policy.g0 must be in \[-10, 10\] rad"),
    ("reproduce.n_test_tasks=100000000", r"n_test_tasks must be in \[1, 1000\]"),
    ("reproduce.train_sizes=[2, 100000000]", r"train_sizes must be in \[2, 1000\]"),
    ("reproduce.reuse_max_per_task=100000000", r"reuse_max_per_task must be in \[1, 10000\]"),
    ("reproduce.improve_max_updates=100000000", r"improve_max_updates must be in \[0, 10000\]"),
]


@pytest.mark.parametrize("override,match", ABSURD)
def test_absurd_values_refused_with_the_allowed_range(override, match):
    with pytest.raises(ConfigError, match=match) as info:
        load_config("smoke", (override,))
    assert "\n" not in str(info.value)


def test_the_shipped_configs_are_within_the_bounds():
    for name in ("paper", "quick", "smoke"):
        load_config(name)


def test_structure_rules_choose_the_other_rules_training_runs(tmp_path):
    """reproduce.structure_rules names the rules learned besides experiment.init's (default:
    all of them); [] leaves only the protocol's own training run per seed."""
    from repro.study.reproduce import StudyOptions, prepare_study, study_jobs

    def train_jobs(*overrides):
        config = load_config("smoke", overrides)
        options = StudyOptions(
            out_dir=tmp_path / "o", recordings_dir=tmp_path / "r", seeds=2, force=True
        )
        study = prepare_study(config, options)
        return sorted(j.key for j in study_jobs(study) if j.stage == "train")

    assert train_jobs() == sorted(
        f"train{r}-s{s}" for r in ("", "-previous", "-scratch") for s in (0, 1)
    )
    assert train_jobs('reproduce.structure_rules=["scratch", "nearest"]') == sorted(
        f"train{r}-s{s}" for r in ("", "-scratch") for s in (0, 1)
    )
    assert train_jobs("reproduce.structure_rules=[]") == ["train-s0", "train-s1"]


UNBOUNDED = {"calibration.param", "calibration.target"}
"""Fields with no bound of their own: a section.key name (checked by its form) and a target."""


def test_every_value_field_carries_its_bounds():
    import dataclasses

    from repro.core.config import RunConfig

    config = RunConfig()
    missing = []
    for section in dataclasses.fields(config):
        for f in dataclasses.fields(getattr(config, section.name)):
            name = f"{section.name}.{f.name}"
            value = getattr(getattr(config, section.name), f.name)
            if isinstance(value, bool) or name in UNBOUNDED:
                continue
            if not {"within", "one_of", "names_among"} & set(f.metadata):
                missing.append(name)
    assert not missing, f"fields without bounds in their metadata: {missing}"


def test_a_bound_is_checked_from_the_fields_metadata():
    import dataclasses

    from repro.core.config import RunConfig

    (field,) = [f for f in dataclasses.fields(RunConfig().power) if f.name == "sigma_g"]
    lo, hi, unit, _, _ = field.metadata["within"]
    load_config("smoke", (f"power.sigma_g={hi}",))
    with pytest.raises(ConfigError, match=rf"power.sigma_g must be in \[{lo:g}, {hi:g}\]{unit}"):
        load_config("smoke", (f"power.sigma_g={hi * 1.5}",))
