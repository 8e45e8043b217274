"""Problem files: every bundled file loads, and invalid input gets an error naming the field."""

from __future__ import annotations

import copy
import sys

import numpy as np
import pytest

from rodbot import ProblemError, load_problem, problem_from_dict
from rodbot.cli import main
from tests.factories import PROBLEMS

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

PAPER = tomllib.loads((PROBLEMS / "paper_robot.toml").read_text())


@pytest.mark.parametrize("path", sorted(PROBLEMS.glob("*.toml")), ids=lambda p: p.stem)
def test_bundled_problem_files_load(path) -> None:
    problem = load_problem(path)
    assert problem.robot.length > 0


def test_paper_robot_file_matches_the_paper() -> None:
    problem = load_problem(PROBLEMS / "paper_robot.toml")
    robot = problem.robot
    assert robot.length == pytest.approx(0.48)
    assert robot.backbone.diameter == pytest.approx(1.5e-3)
    assert robot.backbone.material.youngs_modulus == pytest.approx(150e9)
    assert robot.backbone.material.density == pytest.approx(6800.0)
    # Eq. 4: module 2's rods sit pi/3 further round than module 1's
    angles = [np.arctan2(m.rods.holes_base[1], m.rods.holes_base[0]) for m in robot.modules]
    np.testing.assert_allclose(np.mod(angles[1] - angles[0], 2 * np.pi), np.pi / 3)
    assert np.linalg.norm(problem.loads[0].force) == pytest.approx(0.1 * 9.80665)


def mutated(path: str, value) -> dict:
    data = copy.deepcopy(PAPER)
    node = data
    keys = path.split("/")
    for key in keys[:-1]:
        node = node[int(key)] if key.isdigit() else node[key]
    last = keys[-1]
    if value is DELETE:
        del node[last]
    else:
        node[int(last) if last.isdigit() else last] = value
    return data


DELETE = object()

INVALID = [
    ("modules/0/lenght", 0.2, "modules[0].lenght", "unknown field"),
    ("colour", "red", "colour", "unknown section"),
    ("modules/0/length", -0.24, "modules[0].length", "positive"),
    ("modules/0/length", "long", "modules[0].length", "number"),
    ("modules/0/disks", 0, "modules[0].disks", "at least 1"),
    ("modules/0/disks", 2.5, "modules[0].disks", "integer"),
    ("backbone/diameter", 0.0, "backbone.diameter", "positive"),
    ("materials/niti/youngs_modulus", -1.0, "materials.niti.youngs_modulus", "positive"),
    ("materials/niti/poisson_ratio", 0.7, "materials.niti.poisson_ratio", "(-1, 0.5]"),
    ("modules/1/rods/pitch_radius", 0.02, "modules[1].rods.pitch_radius", "does not fit inside the disk"),
    ("modules/1/rods/material", "steel", "modules[1].rods.material", "unknown material"),
    ("gravity/vector", [0.0, 9.8], "gravity.vector", "shape 3"),
    ("loads/0/disk", 99, "loads[0].disk", "disk index"),
    ("actuation/configuration", [[0.5, 0.0]], "actuation.configuration", "shape 2 x 2"),
    ("modules/0/rods/base_twist", "loose", "modules[0].rods.base_twist", "'free', 'clamped'"),
    ("materials/niti/poisson_ratio", "soft", "materials.niti.poisson_ratio", "number"),
    ("discretization/degree", 12, "discretization.degree", "at most 9"),
]


@pytest.mark.parametrize("path, value, field, reason", INVALID, ids=[case[2] for case in INVALID])
def test_invalid_fields_are_named(path, value, field, reason) -> None:
    with pytest.raises(ProblemError) as error:
        problem_from_dict(mutated(path, value))
    assert error.value.field == field
    assert reason in error.value.reason


def test_missing_required_field_is_named() -> None:
    with pytest.raises(ProblemError, match=r"modules\[0\]\.length: is required"):
        problem_from_dict(mutated("modules/0/length", DELETE))


def test_rod_too_short_to_reach_its_end_disk() -> None:
    data = mutated("actuation/configuration", DELETE)
    data["actuation"]["length_changes"] = [-0.2, 0.0, 0.0, 0.0, 0.0, 0.0]
    with pytest.raises(ProblemError) as error:
        problem_from_dict(data)
    assert error.value.field.startswith("actuation.rod_lengths[0]")
    assert "too short" in error.value.reason


def test_not_toml_is_reported(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[modules\nlength = ")
    with pytest.raises(ProblemError, match="not valid TOML"):
        load_problem(bad)


def test_command_line_reports_bad_input_without_traceback(capsys) -> None:
    code = main(["solve", str(PROBLEMS / "paper_robot.toml"), "--set", "modules[0].length=-1"])
    captured = capsys.readouterr()
    assert code == 2
    assert "modules[0].length: must be positive" in captured.err
    assert "Traceback" not in captured.err + captured.out


def test_override_of_actuation_mode_replaces_the_file_mode() -> None:
    problem = load_problem(PROBLEMS / "paper_robot.toml", ["actuation.length_changes=[0, 0, 0, 0, 0, 0]"])
    np.testing.assert_allclose(problem.rod_lengths, problem.robot.reference_rod_lengths())
