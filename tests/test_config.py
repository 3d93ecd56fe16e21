"""Run configuration (issue 3)."""

import pytest

from repro.config import ConfigError, builtin_names, load_config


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


@pytest.mark.parametrize(
    "overrides,match",
    [
        (("experiment.nope=1",), "unknown key experiment.nope"),
        (("nosection.x=1",), r"unknown section \[nosection\]"),
        (("experiment.n_tasks=abc",), "must be an integer"),
        (("experiment.n_tasks=0",), "n_tasks must be >= 1"),
        (("experiment.init=random",), "init must be one of"),
        (("power.sigma_g=-1",), "sigma"),
        (("experiment.threshold=nan",), "not finite|threshold"),
        (("noequals",), "section.key=value"),
        (("recording.trajectories=3",), "true or false"),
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
