"""Sweeps: grid specs, rows against direct solves, resuming a killed sweep, backends, failed cases."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from rodbot import ForwardSolver, ProblemError, SolverOptions, load_problem
from rodbot.results.sweep import SweepResult
from rodbot.tasks.methods import Collocation
from rodbot.tasks.sweep import GridAxis, Sweep, SweepOptions, SweepProgress, run_sweep
from rodbot.tasks.sweep_store import read_sweep
from tests.factories import PROBLEMS

SMALL = ("modules[0].disks=4", "discretization.elements_per_length=4")  # 785 variables, built in about 1 s
MODULE = PROBLEMS / "single_module.toml"
BEND = ["actuation.configuration[0][0]=0.2:0.6:3", "actuation.configuration[0][1]=0,pi/2"]
SERIAL = SweepOptions(workers=1, chunk_size=2)


def small_sweep(specs: list[str] = BEND) -> Sweep:
    return Sweep.grid(MODULE, specs, SMALL)


def assert_same_rows(a: SweepResult, b: SweepResult, atol: float = 0.0) -> None:
    """Case by case: the same inputs, statuses, poses and forces."""
    assert [(r.case, r.stage, r.inputs, r.status) for r in a.rows] == [(r.case, r.stage, r.inputs, r.status)
                                                                        for r in b.rows]
    for x, y in zip(a.rows, b.rows):
        np.testing.assert_allclose(x.tip_position, y.tip_position, atol=atol, rtol=0)
        np.testing.assert_allclose(x.tip_rotation, y.tip_rotation, atol=atol, rtol=0)
        np.testing.assert_allclose(x.base_forces, y.base_forces, atol=1e3 * atol, rtol=0)


def test_grid_specs() -> None:
    assert GridAxis.parse("loads[0].mass=0:0.2:3").values == ("0.0", "0.1", "0.2")
    assert GridAxis.parse("a.b=0:pi:2").values == ("0.0", repr(np.pi))
    assert GridAxis.parse("a.b=1,2.5,pi/2").values == ("1.0", "2.5", repr(np.pi / 2))
    assert GridAxis.parse("a.n=3,4").values == ("3", "4")
    assert GridAxis.parse("a.c=[[0.1, 0]],[[0.2, 1]]").values == ("[[0.1, 0]]", "[[0.2, 1]]")
    assert len(small_sweep().cases) == 6
    for bad in ("loads[0].mass", "=1,2", "a=0:1", "a=0:1:x", "a=0:1:0", "a=0:sin(1):3", "a=1,,2", "status=1,2"):
        with pytest.raises(ProblemError):
            GridAxis.parse(bad)


def test_a_bad_case_is_refused_before_any_build() -> None:
    with pytest.raises(ProblemError, match="case 1"):
        Sweep.grid(MODULE, ["modules[0].disks=4,0"], SMALL).problems()
    with pytest.raises(ProblemError, match="no_such_field"):
        run_sweep(Sweep.grid(MODULE, ["no_such_field=1,2"], SMALL), options=SERIAL)


def test_rows_are_the_direct_solves_of_their_cases() -> None:
    # two models (3 and 4 disks) and two bends: each row against its own solver, built for the case alone
    sweep = Sweep.grid(MODULE, ["modules[0].disks=3,4", "actuation.configuration[0][0]=0.3,0.5"],
                       ("discretization.elements_per_length=4",))
    result = run_sweep(sweep, options=SERIAL)
    assert result.complete and len(result.rows) == 4 and not result.failures
    for row in result.rows:
        problem = load_problem(MODULE, sweep.assignments(row.case))
        direct = ForwardSolver(problem, SolverOptions(verify=False)).solve()
        np.testing.assert_allclose(row.tip_position, direct.tip_position, atol=1e-9)
        np.testing.assert_allclose(row.base_forces, [r.base_axial_force for r in direct.actuation_rods], atol=1e-6)


def test_a_killed_sweep_resumes_without_solving_a_case_twice(tmp_path: Path) -> None:
    sweep = small_sweep()
    whole = run_sweep(sweep, tmp_path / "whole.parquet", SERIAL)
    out = tmp_path / "killed.parquet"
    first: list[int] = []

    def kill_after_two_chunks(progress: SweepProgress) -> None:
        first.extend(progress.cases)
        if len(first) >= 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, out, SERIAL, progress=kill_after_two_chunks)
    assert not out.exists()
    saved = read_sweep(out)  # the parts written before the kill
    assert not saved.complete and sorted(r.case for r in saved.rows) == sorted(first) == [0, 1, 2, 3]
    second: list[SweepProgress] = []
    resumed = run_sweep(sweep, out, SERIAL, progress=second.append)
    again = [case for p in second for case in p.cases]
    assert second[0].resumed == 4 and sorted(again) == [4, 5]  # only the missing cases were solved
    assert out.is_file() and not (tmp_path / "killed.parquet.parts").exists()
    assert_same_rows(resumed, whole)
    assert_same_rows(read_sweep(out), whole)
    # a finished table is read, not solved again
    third: list[SweepProgress] = []
    run_sweep(sweep, out, SERIAL, progress=third.append)
    assert [p.cases for p in third] == [()] and third[0].resumed == 6


def test_an_output_of_another_sweep_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "s.parquet"
    run_sweep(small_sweep(["actuation.configuration[0][0]=0.2,0.3"]), out, SERIAL)
    with pytest.raises(ProblemError, match="another sweep"):
        run_sweep(small_sweep(["actuation.configuration[0][0]=0.2,0.4"]), out, SERIAL)
    (tmp_path / "junk.parquet").write_text("not a table")
    with pytest.raises(ProblemError, match="not a readable Parquet file"):
        run_sweep(small_sweep(["actuation.configuration[0][0]=0.2,0.3"]), tmp_path / "junk.parquet", SERIAL)


def test_a_failed_case_is_a_row_with_its_status(tmp_path: Path) -> None:
    # one Ipopt iteration, no continuation: the bent cases cannot converge, the straight one can
    stubborn = Collocation(SolverOptions(max_iterations=1, continuation=False, verify=False, cold_newton=False))
    sweep = small_sweep(["actuation.configuration[0][0]=0,0.6"])
    result = run_sweep(sweep, tmp_path / "f.parquet", SweepOptions(workers=1, method=stubborn))
    table = read_sweep(tmp_path / "f.parquet")
    assert [r.case for r in table.rows] == [0, 1]
    failed = table.rows[1]
    assert not failed.success and failed.status == "iteration_limit" and "Maximum_Iterations" in failed.message
    assert table.rows[0].success and [r.status for r in result.rows] == [r.status for r in table.rows]
    assert len(result.failures) == 1


def test_stages_hang_a_load_from_each_case() -> None:
    sweep = Sweep.grid(MODULE, ["actuation.configuration[0][0]=0.3,0.5"],
                       (*SMALL, 'loads=[{disk="tip", force=[0.0, 0.0, 0.0]}]'),
                       stages=((), ("loads[0].force=[0.2, 0.0, 0.0]",)))
    result = run_sweep(sweep, options=SERIAL)
    assert [(r.case, r.stage) for r in result.rows] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    loaded = load_problem(MODULE, sweep.assignments(1, 1))
    direct = ForwardSolver(loaded, SolverOptions(verify=False)).solve()  # frictionless: no history
    np.testing.assert_allclose(result.rows[3].tip_position, direct.tip_position, atol=1e-9)
    assert result.rows[3].tip_position[0] > result.rows[2].tip_position[0]  # pushed along +x


def test_json_and_csv_of_a_sweep_read_back(tmp_path: Path) -> None:
    result = run_sweep(small_sweep(["actuation.configuration[0][0]=0.2,0.3"]), options=SERIAL)
    result.write_json(tmp_path / "s.json")
    assert_same_rows(SweepResult.read_json(tmp_path / "s.json"), result)
    result.write_csv(tmp_path / "s.csv")
    header, *lines = (tmp_path / "s.csv").read_text().splitlines()
    assert header.split(",")[:3] == ["case", "stage", "actuation.configuration[0][0]"] and len(lines) == 2


@pytest.mark.slow  # 6-8 s: the default run must stay within its 5 minutes on 2 cores
def test_local_processes_and_a_dask_cluster_agree_case_by_case(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    sweep = small_sweep()
    local = run_sweep(sweep, tmp_path / "local.parquet", SweepOptions(workers=2, chunk_size=2))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask = run_sweep(sweep, tmp_path / "dask.parquet", SweepOptions(cluster=cluster, chunk_size=2))
    assert local.complete and dask.complete and not local.failures
    assert_same_rows(local, dask)
    assert_same_rows(read_sweep(tmp_path / "dask.parquet"), local)


def test_a_list_of_cases_is_the_grid_it_lists(tmp_path: Path) -> None:
    cases = tmp_path / "cases.csv"
    cases.write_text("actuation.configuration[0][0],actuation.configuration[0][1]\n0.2,0\n0.4,1.5707963267948966\n")
    listed = run_sweep(Sweep.from_csv(MODULE, cases, SMALL), options=SERIAL)
    grid = run_sweep(small_sweep(["actuation.configuration[0][0]=0.2:0.4:2", "actuation.configuration[0][1]=0,pi/2"]),
                     options=SERIAL)
    assert [r.inputs for r in listed.rows] == [("0.2", "0"), ("0.4", "1.5707963267948966")]
    for row, case in zip(listed.rows, (0, 3)):
        np.testing.assert_allclose(row.tip_position, grid.rows[case].tip_position, atol=1e-9)
    cases.write_text("actuation.configuration[0][0]\n0.2,0.3\n")
    with pytest.raises(ProblemError, match="row 2"):
        Sweep.from_csv(MODULE, cases, SMALL)


def test_the_table_keeps_every_input_as_written(tmp_path: Path) -> None:
    hypothesis = pytest.importorskip("hypothesis")
    from hypothesis import strategies as st

    from rodbot.results.result import SolveStatus
    from rodbot.results.sweep import SweepRow
    from rodbot.tasks.sweep_store import SweepStore

    numbers = st.one_of(st.integers(-10**6, 10**6).map(str), st.floats(allow_nan=False, allow_infinity=False).map(repr),
                        st.sampled_from(["0", "1.0", "1e3", "0.10", "[1, 2]", "true", '"text"']))

    @hypothesis.settings(max_examples=40, deadline=None)
    @hypothesis.given(st.lists(numbers, min_size=1, max_size=6))
    def round_trip(texts: list[str]) -> None:
        rows = tuple(SweepRow.failed(k, 0, (t,), SolveStatus.FAILED, "m", 1) for k, t in enumerate(texts))
        result = SweepResult("p", ("k",), ("rod_1_1",), len(rows), 1, rows, 0.0)
        path = Path(tempfile.mkdtemp(dir=tmp_path)) / "t.parquet"
        SweepStore(path, "f", result).finish(result)
        assert [r.inputs[0] for r in read_sweep(path).rows] == texts
        assert [r.inputs[0] for r in SweepResult.from_dict(result.to_dict()).rows] == texts

    round_trip()


def test_a_case_starts_warm_from_its_neighbour_only_where_the_actuation_stays() -> None:
    loads = run_sweep(Sweep.grid(MODULE, ["loads[0].force=[0.0,0,0],[0.1,0,0],[0.2,0,0]"],
                                 (*SMALL, 'loads=[{disk="tip"}]')), options=SERIAL)
    bends = run_sweep(small_sweep(["actuation.configuration[0][0]=0.2,0.3,0.4"]), options=SERIAL)
    # chunks of two: the first case of each chunk starts cold
    assert ["warm start" in r.message for r in loads.rows] == [False, True, False]
    assert not any("warm start" in r.message for r in bends.rows)


def test_rows_of_a_tendon_robot_carry_its_tendon_tensions(tmp_path: Path) -> None:
    # tendon 1 of the two-segment TDCR with friction: a negative demand leaves it slack; tendon 5 stays at 2 N
    sweep = Sweep.grid(PROBLEMS / "tdcr_two_segment.toml", ["actuation.tendon_tensions[0]=-1,2"],
                       ("modules[0].disks=3", "modules[1].disks=3", "friction={coefficient=0.1}",
                        "model.tendon_disk_force=resultant"))
    result = run_sweep(sweep, tmp_path / "t.parquet", options=SERIAL)
    assert result.complete and not result.failures
    names = load_problem(PROBLEMS / "tdcr_two_segment.toml").robot.tendon_names()
    assert result.rod_names == tuple(names)
    np.testing.assert_allclose([row.base_forces for row in result.rows],
                               [[0.0, 0, 0, 0, 2, 0], [2.0, 0, 0, 0, 2, 0]], atol=1e-9)
    again = read_sweep(tmp_path / "t.parquet")
    assert again.columns()["tendon_1_1_base_force"] == pytest.approx([0.0, 2.0], abs=1e-9)


def test_a_capacity_sweep_gives_the_beam_capacity_of_every_case(tmp_path) -> None:
    # the bare cantilever under a transverse tip load, limited by its allowable stress at the clamp:
    # the clamp moment is P z_tip (statics of the whole rod), so P = sigma I / (r z_tip), and for the
    # small deflection Euler-Bernoulli's P = sigma I / (r L) holds to the deflection's order
    from dataclasses import replace

    from rodbot.tasks.capacity import CapacityCriteria, CapacityTask

    allowable, length = 2e6, 0.5
    task = CapacityTask(CapacityCriteria(stress=True, stability=False), direction=(1.0, 0.0, 0.0))
    sweep = Sweep.grid(PROBLEMS / "cantilever.toml", ["backbone.diameter=1.5e-3,2e-3"],
                       ("loads=[]", f"materials.steel.allowable_stress={allowable!r}"))
    sweep = replace(sweep, task=task)
    out = tmp_path / "capacity.parquet"
    result = run_sweep(sweep, out, SERIAL)
    assert not result.failures, result.failures
    assert result.extra_columns == CapacityTask.columns
    capacity = result.column("capacity")
    assert result.labels("criterion") == ("stress", "stress") and result.labels("limit_rod") == ("backbone",) * 2
    np.testing.assert_allclose(result.column("limit_arc_length"), 0.0, atol=1e-9)  # at the clamp
    for row, diameter, found in zip(result.rows, (1.5e-3, 2e-3), capacity):
        second_moment = np.pi * diameter**4 / 64
        assert allowable * second_moment / (diameter / 2 * row.tip_position[2]) == pytest.approx(found, rel=1e-6)
        assert allowable * second_moment / (diameter / 2 * length) == pytest.approx(found, rel=1e-4)
    # the table on disk holds the capacity columns, and a second run reads it instead of solving
    again = read_sweep(out)
    assert again.extra_columns == CapacityTask.columns
    np.testing.assert_array_equal(again.column("capacity"), capacity)
    assert run_sweep(sweep, out, SERIAL).column("capacity").tolist() == capacity.tolist()
