"""The command line: every command's --json reads back into its result type, and agrees with the API."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rodbot import ForwardSolver, IKResult, PathResult, SolverOptions, StaticsResult, __version__, load_problem
from rodbot.cli import main
from rodbot.results.sweep import SweepResult
from rodbot.tasks.sweep_store import read_sweep
from tests.factories import PROBLEMS

MODULE = str(PROBLEMS / "single_module.toml")
SMALL = ["--set", "modules[0].disks=4", "--set", "discretization.elements_per_length=4"]


def small_paper_robot(folder: Path) -> Path:
    """The paper's robot file with 4 disks per module and 4 elements per length (a study in seconds)."""
    problem = folder / "robot.toml"
    problem.write_text((PROBLEMS / "paper_robot.toml").read_text().replace("disks = 8", "disks = 4")
                       .replace("elements_per_length = 16", "elements_per_length = 4"))
    return problem


def small_problem(*overrides: str):
    return load_problem(MODULE, ["modules[0].disks=4", "discretization.elements_per_length=4", *overrides])


def test_solve_json_reads_back_and_is_the_api_solve(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    assert main(["solve", MODULE, *SMALL, "--no-stability", "--json", str(out)]) == 0
    again = StaticsResult.read_json(out)
    direct = ForwardSolver(small_problem()).solve()
    assert again.success and again.status == direct.status
    np.testing.assert_array_equal(again.tip_position, direct.tip_position)  # full precision in JSON
    np.testing.assert_array_equal(again.rod("rod_1_1").force, direct.rod("rod_1_1").force)


def test_ik_json_reads_back_and_its_rod_lengths_reach_the_target(tmp_path: Path) -> None:
    out = tmp_path / "ik.json"
    target = [0.05, 0.0, 0.23]
    code = main(["ik", MODULE, *SMALL, f"--target={target[0]},{target[1]},{target[2]}", "--json", str(out)])
    assert code == 0
    result = IKResult.read_json(out)
    assert result.reached and isinstance(result.statics, StaticsResult)
    # the forward statics at the rod lengths it found, solved afresh, put the tip on the target
    forward = ForwardSolver(small_problem()).solve(small_problem().with_rod_lengths(result.rod_lengths))
    np.testing.assert_allclose(forward.tip_position, target, atol=1e-6)
    np.testing.assert_allclose(result.statics.tip_position, forward.tip_position, atol=1e-8)


@pytest.mark.slow  # the square method's command-line IK (about 5 s); the default IK command stays default
def test_ik_square_method_reaches_the_target_or_names_the_option(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ik.json"
    target = [0.05, 0.0, 0.23]
    # three rods and a position target: square (from the straight rods its Newton solve may need the fallback)
    assert main(["ik", MODULE, *SMALL, f"--target={target[0]},{target[1]},{target[2]}", "--method", "square",
                 "--no-stability", "--quiet", "--json", str(out)]) == 0
    result = IKResult.read_json(out)
    assert result.reached and result.method in ("square", "reduced_space")
    forward = ForwardSolver(small_problem()).solve(small_problem().with_rod_lengths(result.rod_lengths))
    np.testing.assert_allclose(forward.tip_position, target, atol=1e-6)
    # a pose target has six equations for three rods: not square
    assert main(["ik", MODULE, *SMALL, "--target=0.05,0,0.23", "--orientation", "0,0.1,0", "--method", "square",
                 "--quiet"]) == 2
    assert "--method" in capsys.readouterr().err


def test_path_json_reads_back_and_agrees_with_its_csv(tmp_path: Path) -> None:
    waypoints = tmp_path / "w.csv"
    waypoints.write_text("rod_1_1,rod_1_2,rod_1_3\n-0.002,0.001,0.001\n")
    out_json, out_csv, out_png = tmp_path / "p.json", tmp_path / "p.csv", tmp_path / "p.png"
    code = main(["path", MODULE, *SMALL, "--waypoints", str(waypoints), "--substeps", "2", "--quiet",
                 "--json", str(out_json), "--csv", str(out_csv), "--plot", str(out_png)])
    assert code == 0
    path = PathResult.read_json(out_json)
    table = np.loadtxt(out_csv, delimiter=",", skiprows=1)
    assert path.success and len(path.steps) == table.shape[0] == 3
    np.testing.assert_array_equal(path.tip_positions.T, table[:, 1:4])
    assert out_png.stat().st_size > 10_000


def test_sweep_json_csv_and_parquet_agree_and_match_a_direct_solve(tmp_path: Path, capsys) -> None:
    out, out_json, out_csv = tmp_path / "s.parquet", tmp_path / "s.json", tmp_path / "s.csv"
    code = main(["sweep", MODULE, *SMALL, "--grid", "actuation.configuration[0][0]=0.2,0.4",
                 "--grid", "actuation.configuration[0][1]=0:pi:2", "--workers", "1", "--quiet",
                 "--out", str(out), "--json", str(out_json), "--csv", str(out_csv), "--json-dir", str(tmp_path),
                 "--plot", str(tmp_path / "s.png")])
    assert code == 0, capsys.readouterr().err
    from_json, from_parquet = SweepResult.read_json(out_json), read_sweep(out)
    assert len(from_json.rows) == len(from_parquet.rows) == 4
    for a, b in zip(from_json.rows, from_parquet.rows):
        assert a.inputs == b.inputs and a.status == b.status
        np.testing.assert_array_equal(a.tip_position, b.tip_position)
        np.testing.assert_array_equal(a.base_forces, b.base_forces)
    header = out_csv.read_text().splitlines()[0].split(",")
    assert header[:4] == ["case", "stage", "actuation.configuration[0][0]", "actuation.configuration[0][1]"]
    last = from_json.rows[3]  # beta 0.4, phi pi
    full = StaticsResult.read_json(last.json_path)
    direct = ForwardSolver(small_problem(f"actuation.configuration=[[0.4, {np.pi!r}]]")).solve()
    np.testing.assert_allclose(full.tip_position, direct.tip_position, atol=1e-9)
    np.testing.assert_array_equal(full.tip_position, last.tip_position)
    assert (tmp_path / "s.png").stat().st_size > 10_000


@pytest.mark.parametrize("arguments, field", [
    (["--grid", "actuation.configuration[0][0]=0:1"], "--grid"),
    (["--grid", "no_such_field=1,2"], "no_such_field"),
    ([], "--grid"),
    (["--grid", "modules[0].disks=3", "--workers", "0"], "--workers"),
])
def test_sweep_refuses_bad_input_with_exit_code_2(tmp_path: Path, capsys, arguments: list[str], field: str) -> None:
    code = main(["sweep", MODULE, "--out", str(tmp_path / "s.parquet"), "--quiet", *arguments])
    error = capsys.readouterr().err
    assert code == 2 and f"invalid problem: {field}" in error and "Traceback" not in error


def test_check_problems_version_and_capacity(capsys) -> None:
    assert main(["check", str(PROBLEMS / "paper_robot.toml")]) == 0
    printed = capsys.readouterr().out
    assert "2 module(s), 16 disks, 6 actuation rods" in printed and "NLP: 4496 variables" in printed
    assert main(["check", MODULE, "--set", "modules[0].disks=0"]) == 2
    assert main(["problems"]) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in ("paper_robot.toml", "cantilever.toml", "single_module.toml"))
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"rodbot {__version__}"
    assert main(["study", "capacity", "--grid", "1"]) == 2
    assert "--grid" in capsys.readouterr().err


def test_every_command_takes_verbose() -> None:
    from rodbot.cli import build_parser

    commands = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for name, command in commands.items():
        assert any("--verbose" in a.option_strings for a in command._actions), name


@pytest.mark.slow
def test_study_workspace_writes_its_table_and_figure(tmp_path: Path, capsys) -> None:
    problem = small_paper_robot(tmp_path)
    code = main(["study", "workspace", "--problem", str(problem), "--grid", "2", "--frictionless",
                 "--workers", "1", "--quiet", "--out", str(tmp_path / "out")])
    printed = capsys.readouterr().out
    assert code == 0, printed
    table = read_sweep(tmp_path / "out" / "workspace_frictionless.parquet")
    assert table.complete and len(table.rows) == 2 * 4 * 2 * 4
    assert "64 tip positions of 64 configurations" in printed
    # beta = 0 for both modules is the straight robot, whatever the phis: the tip on the axis
    straight = [r for r in table.rows if r.inputs[0].startswith("[[0.0,") and ", [0.0," in r.inputs[0]]
    assert len(straight) == 16
    for row in straight:
        np.testing.assert_allclose(row.tip_position[:2], 0.0, atol=1e-9)
    assert (tmp_path / "out" / "workspace_frictionless.png").stat().st_size > 10_000


@pytest.mark.slow
def test_study_capacity_gives_one_capacity_to_one_robot(tmp_path: Path, capsys) -> None:
    # in-plane shapes at beta in {0, pi/4}: where module 2 is straight, S1 and C1 (phi_1 = 0) are one
    # robot, as are S2 and C2 (phi_1 = pi); where module 1 is straight, S1 and C2 (phi_2 = pi) are,
    # and S2 and C1; all four straight robots are the same. Equal robots must have equal capacities,
    # found from different rows of the grid
    problem = small_paper_robot(tmp_path)
    code = main(["study", "capacity", "--problem", str(problem), "--grid", "2", "--workers", "1", "--quiet",
                 "--out", str(tmp_path / "out")])
    printed = capsys.readouterr().out
    assert code == 0, printed
    table = read_sweep(tmp_path / "out" / "capacity_frictionless.parquet")
    assert table.complete and not table.failures and len(table.rows) == 16
    from rodbot.studies import in_plane_maps

    maps = {shape: 1e3 * grams for shape, grams in in_plane_maps(table, 2, "capacity_mass").items()}
    for shape in ("S2", "C1", "C2"):
        assert maps[shape][0, 0] == pytest.approx(maps["S1"][0, 0], rel=1e-6)
    for a, b in (("S1", "C1"), ("S2", "C2")):
        assert maps[a][1, 0] == pytest.approx(maps[b][1, 0], rel=1e-6)
    for a, b in (("S1", "C2"), ("S2", "C1")):
        assert maps[a][0, 1] == pytest.approx(maps[b][0, 1], rel=1e-6)
    assert set(table.labels("criterion")) <= {"deflection", "stress", "stability"}
    assert "median capacity C1, C2" in printed
    assert (tmp_path / "out" / "capacity_frictionless.png").stat().st_size > 10_000


@pytest.mark.slow
def test_study_configurations_hangs_each_weight_on_its_configuration(tmp_path: Path, capsys) -> None:
    from rodbot.studies import PAPER_CONFIGURATIONS, configured

    problem = small_paper_robot(tmp_path)
    code = main(["study", "configurations", "--problem", str(problem), "--frictionless", "--workers", "1",
                 "--quiet", "--out", str(tmp_path / "out")])
    printed = capsys.readouterr().out
    assert code == 0, printed
    table = read_sweep(tmp_path / "out" / "configurations_frictionless.parquet")
    assert table.complete and len(table.rows) == 2 * 21
    # Conf5 under -250 g, against the old route: the configured problem solved directly
    row = table.stage(1)[16]
    assert row.inputs[1] == "-0.25"
    direct = ForwardSolver(configured(load_problem(problem, ["friction.enabled=false"]),
                                      PAPER_CONFIGURATIONS["Conf5"], -0.25), SolverOptions(verify=False)).solve()
    np.testing.assert_allclose(row.tip_position, direct.tip_position, atol=1e-8)
    assert "Conf5 -250 g" in printed
    assert (tmp_path / "out" / "configurations_frictionless.png").stat().st_size > 10_000


@pytest.mark.slow  # a capacity sweep (about 8 s); the capacity command's own test stays default
def test_sweep_capacity_json_reads_back_with_the_beam_capacity_of_each_case(tmp_path: Path, capsys) -> None:
    # a bare cantilever's transverse tip capacity under an allowable stress at the clamp:
    # P z_tip = sigma I / r (the clamp moment of the whole rod), per swept diameter
    out = tmp_path / "capacity.json"
    code = main(["sweep", str(PROBLEMS / "cantilever.toml"), "--grid", "backbone.diameter=1.5e-3,2e-3",
                 "--set", "loads=[]", "--set", "materials.steel.allowable_stress=2e6", "--capacity",
                 "--direction", "1,0,0", "--criteria", "stress", "--workers", "1", "--quiet",
                 "--out", str(tmp_path / "capacity.parquet"), "--json", str(out)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "limited by stress" in printed
    result = SweepResult.read_json(out)
    assert result.extra_columns[:3] == ("capacity", "capacity_mass", "criterion")
    for row, diameter, capacity in zip(result.rows, (1.5e-3, 2e-3), result.column("capacity")):
        second_moment = np.pi * diameter**4 / 64
        assert 2e6 * second_moment / (diameter / 2 * row.tip_position[2]) == pytest.approx(capacity, rel=1e-6)
    # the capacity options are checked before anything is built
    assert main(["sweep", str(PROBLEMS / "cantilever.toml"), "--grid", "backbone.diameter=1.5e-3,2e-3",
                 "--capacity", "--criteria", "stress", "--out", str(tmp_path / "other.parquet")]) == 2
