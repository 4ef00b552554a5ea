"""The law as a tagged union in the scenario YAML (``law: !Known {}``, ``!Redundant {subtask:
...}``, ``!Uncertain {kinematic_adaptation: ...}``): only the chosen law's block, its own
validation, the old format converted on load (to the same scenario), ``--config`` overrides
inside the law's block, ``show-config`` round trips, and one-line errors naming the field.

The old-format files are written here from the committed ones by an independent rewrite (the
law's block moved back to the top level with PyYAML), not by the loader's converter."""

import dataclasses
import warnings

import numpy as np
import pytest
import yaml
from pydrake.common.yaml import yaml_load_typed
from safl.models.robots.planar import make_planar_arm_plant
from safl.models.scenarios.io import available_scenarios, dump_scenario, load_scenario, scenario_path
from safl.models.scenarios.schema import Scenario
from safl.systems.control.config import (
    LAW_CONFIGS,
    AflConfig,
    KinematicAdaptationConfig,
    Known,
    Redundant,
    SubtaskConfig,
    Uncertain,
)
from safl.systems.control.factory import LAWS, ControllerOptions, make_task_space_controller

from safl.cli import main

TAGS = {"known": "!Known", "redundant": "!Redundant", "uncertain": "!Uncertain"}


class _TagLoader(yaml.SafeLoader):
    """PyYAML reading ``!Tag`` mappings as ``{"_tag": ..., **mapping}`` (the test's own reader)."""


_TagLoader.add_multi_constructor(
    "!", lambda loader, suffix, node: {"_tag": suffix, **loader.construct_mapping(node, deep=True)}
)


def old_format(text: str, all_blocks: bool = False) -> str:
    """The committed scenario ``text`` in the old format: ``law: <name>`` and the law's block at
    the top level (``all_blocks``: both old blocks, as the old ``show-config`` printed them)."""
    data = yaml.load(text, Loader=_TagLoader)
    law = data.pop("law")
    tag = law.pop("_tag")
    data["law"] = {"Known": "known", "Redundant": "redundant", "Uncertain": "uncertain"}[tag]
    data.update(law)
    if all_blocks:
        data.setdefault("subtask", {"k_s": 0.0, "c_s": 1.0, "objective": "joint_limits"})
        data.setdefault("kinematic_adaptation", {"Gamma_J": [1.0, 1.0], "l_hat0": [0.5, 0.5]})
    return yaml.safe_dump(data, sort_keys=False)


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def _one_line_error(match, **kwargs):
    with pytest.raises(ValueError) as err:
        load_scenario(**kwargs)
    message = str(err.value)
    assert "\n" not in message, message
    assert message.startswith(match), message
    return message


# ----------------------------------------------------------------------------- the committed files
@pytest.mark.parametrize("name", available_scenarios())
def test_committed_files_hold_only_the_chosen_laws_block(name):
    data = yaml.load(scenario_path(name).read_text(), Loader=_TagLoader)
    assert "subtask" not in data and "kinematic_adaptation" not in data
    s = load_scenario(name)
    assert data["law"]["_tag"] == type(s.law).__name__ and TAGS[s.law.name] == "!" + type(s.law).__name__
    assert set(data["law"]) - {"_tag"} == {f.name for f in dataclasses.fields(s.law)}


@pytest.mark.parametrize("name", available_scenarios())
def test_old_format_loads_to_the_same_scenario_with_a_one_line_warning(name, tmp_path):
    new = load_scenario(name)
    for all_blocks in (False, True):
        path = _write(tmp_path, f"{name}-old.yaml", old_format(scenario_path(name).read_text(), all_blocks))
        with pytest.warns(FutureWarning) as record:
            old = load_scenario(filename=path)
        assert dump_scenario(old) == dump_scenario(new)  # the blocks the law does not read are dropped
        (w,) = record
        text = str(w.message)
        assert "\n" not in text and "old law format" in text and f"write law: {TAGS[new.law.name]}" in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # negative control: the committed (new-format) file does not warn
        load_scenario(filename=scenario_path(name))


@pytest.mark.parametrize("name", available_scenarios())
def test_show_config_prints_the_tagged_law_and_loads_back(name, tmp_path, capsys):
    assert main(["show-config", "--scenario", name]) == 0
    out = capsys.readouterr().out
    committed = load_scenario(name)
    tag = TAGS[committed.law.name]
    assert f"\nlaw: {tag}" in out and "\nsubtask:" not in out and "\nkinematic_adaptation:" not in out
    via_drake = yaml_load_typed(schema=Scenario, data=out)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        via_file = load_scenario(filename=_write(tmp_path, "dump.yaml", out))
    assert dump_scenario(via_drake) == dump_scenario(via_file) == out == dump_scenario(committed)
    assert via_file.law == committed.law and type(via_file.law) is type(committed.law)


def test_dump_of_the_default_scenario_tags_the_first_alternative():
    text = dump_scenario(Scenario())
    assert "\nlaw: !Known {}\n" in text  # Drake leaves the union's first alternative untagged
    assert isinstance(yaml_load_typed(schema=Scenario, data=text).law, Known)


# ----------------------------------------------------------------------------- overrides
def test_overrides_inside_the_law_block(tmp_path, capsys):
    base = load_scenario("redundant")
    assert base.law.subtask == SubtaskConfig(k_s=10.0, c_s=1.0, objective="joint_limits")
    tagged = load_scenario("redundant", overrides=_write(tmp_path, "a.yaml", "law: !Redundant {subtask: {k_s: 3}}\n"))
    untagged = load_scenario("redundant", overrides=_write(tmp_path, "b.yaml", "law:\n  subtask:\n    k_s: 3\n"))
    assert tagged.law == untagged.law == Redundant(SubtaskConfig(k_s=3.0, c_s=1.0, objective="joint_limits"))
    with pytest.warns(FutureWarning, match="old law format"):  # the old top-level block, onto its law
        old = load_scenario("redundant", overrides=_write(tmp_path, "c.yaml", "subtask: {k_s: 3}\n"))
    assert old.law == tagged.law
    # the common overrides still apply, and leave the law as it is
    other = load_scenario("redundant", overrides=_write(tmp_path, "d.yaml", "duration_s: 5\ngains: {K_r: [9, 8, 7]}\n"))
    assert (other.duration_s, other.gains.K_r, other.law) == (5.0, [9.0, 8.0, 7.0], base.law)
    # through the CLI: show-config --config prints the merged law block
    cfg = _write(tmp_path, "e.yaml", "law: {kinematic_adaptation: {Gamma_J: [2.0, 3.0]}}\n")
    assert main(["show-config", "--scenario", "uncertain-jacobian", "--config", str(cfg)]) == 0
    printed = yaml_load_typed(schema=Scenario, data=capsys.readouterr().out)
    committed = load_scenario("uncertain-jacobian").law.kinematic_adaptation
    assert printed.law == Uncertain(dataclasses.replace(committed, Gamma_J=[2.0, 3.0]))


def test_override_to_another_law_starts_from_that_laws_defaults(tmp_path):
    s = load_scenario("known-jacobian", overrides=_write(tmp_path, "u.yaml", "law: !Uncertain {}\n"))
    assert s.law == Uncertain() and s.law.kinematic_adaptation == KinematicAdaptationConfig()
    s = load_scenario("uncertain-jacobian", overrides=_write(tmp_path, "k.yaml", "law: !Known {}\n"))
    assert s.law == Known()


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "text, match",
    [
        ("law: !Redundant {subtask: {k_z: 1}}\n", "law.subtask.k_z: unknown key"),
        ("law: !Redundent {}\n", "law: unknown tag !Redundent"),
        ("law: !Known\n", "law: the tag !Known at line 1"),
        ("law: !Known {subtask: {}}\n", "law.subtask: unknown key"),
        ("law: !Redundant {subtask: {c_s: 0}}\n", "law.subtask.c_s: must be a finite number in (0, inf)"),
        ("law: !Redundant {subtask: {k_s: abc}}\n", "law.subtask.k_s: expected a number"),
        ("law: !Redundant {subtask: 5}\n", "law.subtask: expected a mapping"),
        ("law: !Redundant {}\nsubtask: {k_s: 1}\n", "subtask: a top-level subtask block is the old format"),
        ("kinematic_adaptation: {Gamma_J: [1, 1, 1]}\n", "kinematic_adaptation: the scenario's law is !Redundant"),
        ("law: psychic\n", "law: expected one of law: !Known {}, law: !Redundant {subtask: {...}}"),
        ("law: 5\n", "law: expected one of !Known {...}, !Redundant {...}, !Uncertain {...}"),
        ("law: [1, 2]\n", "law: expected one of"),
        ("law: !Uncertain {}\n", "law: !Uncertain needs a square Jacobian (n = m), robot.variant '3dof'"),
        ("gains: !Redundant {K_r: [1, 2, 3]}\n", "gains: unexpected tag !Redundant"),
    ],
)
def test_bad_law_blocks_fail_with_one_line_naming_the_field(text, match, tmp_path):
    message = _one_line_error(match, name="redundant", overrides=_write(tmp_path, "bad.yaml", text))
    if "unknown key" in message and "k_z" in message:
        assert "did you mean law.subtask.k_s?" in message
    if "unknown tag" in message:
        assert "did you mean !Redundant?" in message


def test_a_full_file_needs_the_tag(tmp_path):
    text = scenario_path("redundant").read_text().replace("law: !Redundant\n", "law:\n")
    _one_line_error("law: expected one of !Known {...}", filename=_write(tmp_path, "untagged.yaml", text))
    load_scenario(filename=_write(tmp_path, "tagged.yaml", scenario_path("redundant").read_text()))  # control


def test_validate_scenario_checks_the_chosen_law_only():
    from safl.models.scenarios.io import validate_scenario

    s = load_scenario("known-jacobian")
    validate_scenario(s)
    s.law = "known"  # a name is not a law configuration
    with pytest.raises(ValueError, match=r"^law: expected one of !Known \{\.\.\.\}"):
        validate_scenario(s)
    s = load_scenario("uncertain-jacobian")
    s.law.kinematic_adaptation.Gamma_J = [1.0, -1.0]
    with pytest.raises(ValueError, match=r"^law\.kinematic_adaptation\.Gamma_J"):
        validate_scenario(s)
    s.law = Known()  # the bad block is gone with the law that had it
    validate_scenario(s)


# ----------------------------------------------------------------------------- Python API
def test_law_names_and_configurations_are_one_table():
    assert list(LAW_CONFIGS) == ["known", "redundant", "uncertain"] and set(LAW_CONFIGS) <= set(LAWS)
    for name, cls in LAW_CONFIGS.items():
        assert cls.name == name and cls().validate(3 if name == "redundant" else 2, 2) is None  # the defaults pass
    assert Redundant.fits(3, 2) and not Redundant.fits(2, 2) and Known.fits(2, 2) and not Uncertain.fits(3, 2)


def test_a_law_configuration_builds_the_same_controller_as_its_name():
    plant, arm = make_planar_arm_plant("3dof")
    sub = SubtaskConfig(k_s=4.0, c_s=2.0)
    args = (plant, arm.joints, arm.end_effector_frame)
    kw = dict(task_axes=arm.task_axes, controller="pd", config=AflConfig(K_r=[50.0, 50.0, 20.0]))
    by_config = make_task_space_controller(*args, law=Redundant(subtask=sub), **kw)
    by_name = make_task_space_controller(*args, law="redundant", options=ControllerOptions(subtask=sub), **kw)
    off = make_task_space_controller(*args, law="redundant", **kw)  # negative control: subtask off
    state = np.array([0.1, 0.4, 1.2, 0.2, -0.1, 0.3])
    desired = np.array([0.62, 0.27, 0.01, 0.0, 0.0, 0.0])

    def tau(ctrl):
        ctx = ctrl.CreateDefaultContext()
        ctrl.get_input_port_estimated_state().FixValue(ctx, state)
        ctrl.get_input_port_desired_trajectory().FixValue(ctx, desired)
        return ctrl.get_output_port_actuation().Eval(ctx).copy()

    np.testing.assert_array_equal(tau(by_config), tau(by_name))
    assert np.max(np.abs(tau(by_config) - tau(off))) > 1e-3
    with pytest.raises(ValueError, match=r"^law: expected one of \["):
        make_task_space_controller(*args, law=SubtaskConfig(), **kw)
