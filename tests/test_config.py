import dataclasses
from typing import Literal

import pytest

from conav_drake.config import ConfigError, check_positive, dump_yaml, from_dict, load_yaml


@dataclasses.dataclass
class Inner:
    gain: float = 1.0
    mode: Literal["fast", "drake"] = "fast"

    def __post_init__(self):
        check_positive("gain", self.gain)


@dataclasses.dataclass
class Outer:
    name: str = "x"
    count: int = 3
    points: list[tuple[float, float]] = dataclasses.field(default_factory=lambda: [(0.0, 0.0)])
    inner: Inner = dataclasses.field(default_factory=Inner)
    maybe: float | None = None


def test_defaults_and_conversion():
    config = from_dict(Outer, {"count": 5, "points": [[1, 2], [3, 4.5]], "inner": {"gain": 2}})
    assert config.count == 5
    assert config.points == [(1.0, 2.0), (3.0, 4.5)]
    assert isinstance(config.inner.gain, float) and config.inner.gain == 2.0
    assert config.maybe is None


@pytest.mark.parametrize(
    "data, message",
    [
        ({"cuont": 1}, "unknown field(s) ['cuont']; allowed fields are"),
        ({"count": 1.5}, "count: must be an integer"),
        ({"count": True}, "count: must be an integer"),
        ({"inner": {"mode": "gazebo"}}, "inner.mode: must be one of ['fast', 'drake'], got 'gazebo'"),
        ({"inner": {"mode": False}}, "got False (YAML reads an unquoted off, on, yes or no as a boolean: quote it)"),
        ({"inner": {"gain": -1}}, "inner.gain: must be > 0"),
        ({"inner": {"speed": 1}}, "inner: unknown field(s) ['speed']"),
        ({"points": [[1, 2, 3]]}, "points[0]: must have 2 entries"),
        ({"name": 3}, "name: must be a string"),
        ({"maybe": "a"}, "maybe:"),
        ([1, 2], "must be a mapping"),
    ],
)
def test_errors_name_the_field(data, message):
    with pytest.raises(ConfigError) as error:
        from_dict(Outer, data)
    assert message in str(error.value)


def test_an_empty_yaml_file_is_an_error(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("# nothing here\n")
    with pytest.raises(ConfigError, match=r"empty.yaml: is empty: give at least one Outer field"):
        load_yaml(Outer, path)


def test_yaml_round_trip(tmp_path):
    config = from_dict(Outer, {"count": 7, "inner": {"mode": "drake"}})
    path = tmp_path / "c.yaml"
    dump_yaml(config, path)
    assert load_yaml(Outer, path) == config


def test_yaml_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("inner:\n  gian: 2\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: inner: unknown field\(s\) \['gian'\]"):
        load_yaml(Outer, path)
    with pytest.raises(ConfigError, match="config file not found"):
        load_yaml(Outer, tmp_path / "missing.yaml")
    path.write_text("inner: [unclosed\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: not valid YAML at line 2, column 1: expected ',' or ']'") as raised:
        load_yaml(Outer, path)
    assert "\n" not in str(raised.value)  # one line, as the diagram's loader gives it
    path.write_bytes(b"inner: 1\x07\n")  # a ReaderError: no line and column, still one line
    with pytest.raises(ConfigError, match=r"bad.yaml: not valid YAML: unacceptable character #x0007") as raised:
        load_yaml(Outer, path)
    assert "\n" not in str(raised.value)


def test_the_cli_policy_help_names_every_policy():
    from conav_drake.commands import POLICY_HELP
    from conav_drake.policy.runner import SHIPPED_MODELS
    from conav_drake.world.policies import SCRIPTED_POLICIES

    listed = {name.strip(" ,") for part in POLICY_HELP.split("(")[1:] for name in part.split(")")[0].split(",")}
    assert listed == set(SCRIPTED_POLICIES) | set(SHIPPED_MODELS)


def test_the_ablation_knows_every_shipped_model_and_each_names_its_variant():
    from conav_drake.control.ablation import LEARNED
    from conav_drake.policy.runner import SHIPPED_MODELS, policy_variant

    assert set(LEARNED) == set(SHIPPED_MODELS)
    assert {name: policy_variant(name) for name in SHIPPED_MODELS} == {
        "v1": "v1", "v2": "v2", "dsrnn": "dsrnn", "v1_deploy": "v1", "v1_offset": "v1", "v1_ppo": "v1",
        "v1_layer": "v1"}
    assert policy_variant("orca") is None
