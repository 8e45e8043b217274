"""Every bad input ends in exit code 2 with a message naming the field, before any NLP is built."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Callable

import pytest

from rodbot import ProblemError, load_problem
from rodbot.cli import main
from rodbot.formulation import statics_nlp
from rodbot.formulation.size import LARGE_NLP
from tests.factories import PROBLEMS

PAPER = str(PROBLEMS / "paper_robot.toml")
SINGLE = str(PROBLEMS / "single_module.toml")
CANTILEVER = str(PROBLEMS / "cantilever.toml")
PARALLEL = str(PROBLEMS / "parallel_robot.toml")
IMAGE = next((PROBLEMS.parent / "docs" / "figures").glob("*.png"))


@pytest.fixture(autouse=True)
def no_nlp(monkeypatch) -> None:
    """Validation comes first: building an NLP in these tests is a failure."""
    def refuse(*args, **kwargs):
        raise AssertionError("an NLP was built for a bad input")

    monkeypatch.setattr(statics_nlp.StaticsNLP, "__init__", refuse)


def write(tmp: Path, name: str, content: str | bytes) -> str:
    path = tmp / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return str(path)


def waypoints(text: str) -> Callable[[Path], list[str]]:
    return lambda tmp: ["path", SINGLE, "--waypoints", write(tmp, "W.csv", text)]


def solve(*settings: str, problem: str = PAPER) -> Callable[[Path], list[str]]:
    return lambda tmp: ["solve", problem, *[part for s in settings for part in ("--set", s)]]


def ik(*options: str, problem: str = SINGLE) -> Callable[[Path], list[str]]:
    return lambda tmp: ["ik", problem, *options]


# (id, argv builder, text the message must contain)
CASES: list[tuple[str, Callable[[Path], list[str]], str]] = [
    # unreadable problem files, for every command
    *[(f"{cmd}-directory", (lambda c, e: lambda tmp: [c, str(tmp), *e])(cmd, extra), "is a directory")
      for cmd, extra in (("solve", []), ("ik", ["--target=0,0,0.2"]), ("path", ["--waypoints", "W.csv"]))],
    *[(f"{cmd}-image", (lambda c, e: lambda tmp: [c, str(IMAGE), *e])(cmd, extra), "binary file")
      for cmd, extra in (("solve", []), ("ik", ["--target=0,0,0.2"]), ("path", ["--waypoints", "W.csv"]))],
    ("binary-file", lambda tmp: ["solve", write(tmp, "p.toml", bytes(range(256)))], "binary file"),
    ("latin-1-file", lambda tmp: ["solve", write(tmp, "p.toml", "name = 'caf\xe9'".encode("latin-1"))],
     "not valid UTF-8"),
    ("not-toml", lambda tmp: ["solve", write(tmp, "p.toml", "[modules\nlength = ")], "not valid TOML"),
    ("missing-file", lambda tmp: ["solve", str(tmp / "none.toml")], "file not found"),
    ("device", lambda tmp: ["solve", "/dev/zero"], "not a regular file"),
    # output paths, checked before the solve
    ("json-missing-dir", lambda tmp: ["solve", PAPER, "--json", str(tmp / "no" / "r.json")], "--json"),
    ("json-is-dir", lambda tmp: ["solve", PAPER, "--json", str(tmp)], "--json"),
    ("plot-missing-dir", lambda tmp: ["solve", PAPER, "--plot", str(tmp / "no" / "r.png")], "--plot"),
    ("plot-is-dir", lambda tmp: ["solve", PAPER, "--plot", str(tmp)], "--plot"),
    ("plot-bad-extension", lambda tmp: ["solve", PAPER, "--plot", str(tmp / "r.xyz")], "--plot"),
    ("plot-no-extension", lambda tmp: ["solve", PAPER, "--plot", str(tmp / "figure")], "--plot"),
    ("csv-missing-dir", lambda tmp: ["path", SINGLE, "--waypoints", write(tmp, "W.csv", "rod_1_1\n0\n"),
                                     "--csv", str(tmp / "no" / "p.csv")], "--csv"),
    ("path-plot-bad-extension", lambda tmp: ["path", SINGLE, "--waypoints", write(tmp, "W.csv", "rod_1_1\n0\n"),
                                             "--plot", str(tmp / "p.doc")], "--plot"),
    # magnitudes
    ("length-1e300", solve("modules[0].length=1e300"), "modules[0].length"),
    ("youngs-1e-300", solve("materials.niti.youngs_modulus=1e-300"), "materials.niti.youngs_modulus"),
    ("youngs-1e300", solve("materials.niti.youngs_modulus=1e300"), "materials.niti.youngs_modulus"),
    ("shear-1e300", solve("materials.steel.shear_modulus=1e300", problem=PARALLEL), "materials.steel.shear_modulus"),
    ("poisson-near-minus-one", solve("materials.niti.poisson_ratio=-0.99999999999"), "materials.niti.poisson_ratio"),
    ("density-1e300", solve("materials.niti.density=1e300"), "materials.niti.density"),
    ("gravity-1e300", solve("gravity.vector=[1e300, 0, 0]"), "gravity.vector"),
    ("force-1e300", solve('loads=[{disk="tip", force=[1e300, 0, 0]}]'), "loads[0].force"),
    ("moment-1e300", solve('loads=[{disk="tip", moment=[0, 1e300, 0]}]'), "loads[0].moment"),
    ("mass-1e300", solve("loads[0].mass=1e300"), "loads[0].mass"),
    ("weight-and-force-too-large", solve('loads=[{disk="tip", mass=1e5, direction=[1e300, 1e300, 0], '
                                         'force=[1e6, 0, 0]}]'), "loads[0].mass"),
    ("disk-mass-1e300", solve("modules[0].disk_mass=1e300"), "modules[0].disk_mass"),
    ("diameter-1e300", solve("backbone.diameter=1e300"), "backbone.diameter"),
    ("disk-radius-1e300", solve("modules[0].disk_radius=1e300"), "modules[0].disk_radius"),
    ("angles-1e300", solve("modules[0].rods.angles=[0, 2, 1e300]"), "modules[0].rods.angles"),
    ("friction-1e300", solve("friction.coefficient=1e300"), "friction.coefficient"),
    ("spring-1e300", solve("friction.spring_tension=1e300"), "friction.spring_tension"),
    ("disks-huge-integer", solve("modules[0].disks=1000000000000"), "modules[0].disks"),
    ("rod-lengths-1e300", solve("actuation.rod_lengths=[1e300, 0.24, 0.24, 0.48, 0.48, 0.48]"),
     "actuation.rod_lengths[0]"),
    ("boolean-in-array", solve("actuation.configuration=[[true, 0], [0.5, 0]]"), "actuation.configuration"),
    ("string-in-array", solve('gravity.vector=["9.8", 0, 0]'), "gravity.vector"),
    # geometry that cannot exist
    ("no-backbone-no-rods", solve("modules[0].backbone=false", problem=CANTILEVER), "modules[0]"),
    ("backbone-wider-than-disk", solve("backbone.diameter=0.04"), "backbone.diameter"),
    ("rod-overlaps-backbone", solve("modules[0].rods.pitch_radius=0.001"), "modules[0].rods.pitch_radius"),
    ("rods-in-one-hole", solve("modules[0].rods.angles=[0, 0, 0]"), "modules[0].rods.angles"),
    ("rods-overlap", solve("modules[0].rods.angles=[0, 0.05, 3]"), "modules[0].rods.angles"),
    ("rods-of-two-modules-overlap", solve("modules[1].rods.angles=[0.01, 2, 4]"), "modules[1].rods.angles"),
    ("explicit-holes-overlap", solve('modules[0].rods={diameter=1e-3, material="niti", '
                                     'holes=[[0.01, 0], [0.0105, 0], [-0.01, 0]]}', problem=SINGLE),
     "modules[0].rods.holes[1]"),
    ("end-holes-overlap", solve("modules[0].rods.holes_end=[[0.0856782745, -0.0151073915], [0.0856782745, -0.015], "
                                "[0.0297557525, 0.0817532580], [-0.0856782745, 0.0151073915], "
                                "[-0.0856782745, -0.0151073915], [0.0297557525, -0.0817532580]]",
                                problem=PARALLEL), "modules[0].rods.holes_end[1]"),
    ("hole-outside-disk", solve('modules[0].rods={diameter=1e-3, material="niti", '
                                'holes=[[0.02, 0], [0, 0.01], [-0.01, 0]]}', problem=SINGLE),
     "modules[0].rods.holes[0]"),
    ("outer-rod-outside-inner-disk", solve("modules[0].disk_radius=0.011", "modules[0].rods.pitch_radius=0.008"),
     "modules[1].rods.pitch_radius"),
    # inverse kinematics options
    ("ik-without-rods", ik("--target=0.1,0,0.4", problem=CANTILEVER), "modules"),
    ("ik-orientation-nan", ik("--target=0,0,0.2", "--orientation=nan,0,0"), "--orientation"),
    ("ik-target-nan", ik("--target=nan,0,0.2"), "--target"),
    ("ik-target-1e300", ik("--target=1e300,0,0"), "--target"),
    ("ik-target-far", ik("--target=30,0,0"), "--target"),
    ("ik-force-limit-negative", ik("--target=0,0,0.2", "--force-limit=-1"), "--force-limit"),
    ("ik-stroke-zero", ik("--target=0,0,0.2", "--stroke=0"), "--stroke"),
    ("ik-stroke-nan", ik("--target=0,0,0.2", "--stroke=nan"), "--stroke"),
    ("ik-stroke-inf", ik("--target=0,0,0.2", "--stroke=inf"), "--stroke"),
    # best configuration options
    ("within-without-best-at", lambda tmp: ["capacity", PAPER, "--within", "0.01"], "--within"),
    ("within-nan", lambda tmp: ["capacity", PAPER, "--best-at", "0.2,0,0.4", "--within", "nan"], "--within"),
    ("trials-zero", lambda tmp: ["capacity", PAPER, "--best-at", "0.2,0,0.4", "--within", "0.01", "--trials", "0"],
     "--trials"),
    ("within-negative", lambda tmp: ["capacity", PAPER, "--best-at", "0.2,0,0.4", "--objective", "compliance",
                                     "--within", "-0.01"], "--within"),
    # waypoint files
    ("waypoints-directory", lambda tmp: ["path", SINGLE, "--waypoints", str(tmp)], "is a directory"),
    ("waypoints-binary", lambda tmp: ["path", SINGLE, "--waypoints", write(tmp, "W.csv", bytes(range(256)))],
     "binary file"),
    ("waypoints-empty", waypoints("rod_1_1\n"), "W.csv"),
    ("waypoints-duplicate-column", waypoints("rod_1_1,rod_1_2,rod_1_1\n0,0,0\n"), "W.csv: column rod_1_1"),
    ("waypoints-unknown-column", waypoints("rod_1_1,rod_9_9\n0,0\n"), "W.csv: column 'rod_9_9'"),
    ("waypoints-empty-column", waypoints("rod_1_1,\n0,0\n"), "W.csv: column 2"),
    ("waypoints-ragged-long", waypoints("rod_1_1,rod_1_2\n0,0\n0,0,0\n"), "W.csv: row 2"),
    ("waypoints-ragged-short", waypoints("rod_1_1,rod_1_2\n0\n"), "W.csv: row 1"),
    ("waypoints-nan", waypoints("rod_1_1,rod_1_2\n0,nan\n"), "W.csv: row 1, column rod_1_2"),
    ("waypoints-inf", waypoints("rod_1_1,tip_fx\n0,0\n0,-inf\n"), "W.csv: row 2, column tip_fx"),
    ("waypoints-text", waypoints("rod_1_1\nabc\n"), "W.csv: row 1, column rod_1_1"),
    ("waypoints-unreachable", waypoints("rod_1_1,rod_1_2\n0,0\n0,0.1\n"), "W.csv: row 2, column rod_1_2"),
    ("waypoints-huge-force", waypoints("tip_fx,tip_fy\n0,1e300\n"), "W.csv: row 1, column tip_fy"),
    ("path-substeps-zero", lambda tmp: ["path", SINGLE, "--waypoints", write(tmp, "W.csv", "rod_1_1\n0\n"),
                                        "--substeps", "0"], "--substeps"),
    ("path-substeps-huge", lambda tmp: ["path", SINGLE, "--waypoints", write(tmp, "W.csv", "rod_1_1\n0\n"),
                                        "--substeps", "1000000000"], "--substeps"),
    # problems too large to build in about a minute
    ("50-modules", solve("modules=[" + ", ".join(f'{{length=0.02, disks=8, disk_radius=0.018, rods={{count=1, '
                                                  f'diameter=1e-3, material="niti", pitch_radius=0.012, '
                                                  f'angles=[{2 * math.pi * w / 50}]}}}}' for w in range(50)) + "]",
                         "actuation={}"), "discretization"),
    ("1000-disks", solve("modules[0].disks=1000", "modules[1].disks=1000"), "discretization"),
    ("elements-per-length-100000", solve("discretization.elements_per_length=100000"), "discretization"),
    ("ik-large", ik("--target=0,0,0.2", "--set", "discretization.elements_per_length=100000"), "discretization"),
]


@pytest.mark.parametrize("argv, expected", [case[1:] for case in CASES], ids=[case[0] for case in CASES])
def test_bad_input_exits_2_naming_the_field(argv, expected, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code = main(argv(tmp_path))
    captured = capsys.readouterr()
    assert code == 2, captured.out + captured.err
    assert captured.err.startswith("rodbot: invalid problem: ")
    assert expected in captured.err
    assert "Traceback" not in captured.err + captured.out
    assert captured.err.count("\n") == 1


def test_size_is_printed_before_the_refusal(capsys) -> None:
    assert main(["solve", PAPER, "--set", "discretization.elements_per_length=200"]) == 2
    captured = capsys.readouterr()
    size = re.fullmatch(r"NLP: (\d+) variables\n", captured.out)
    assert size is not None and int(size.group(1)) > LARGE_NLP
    assert size.group(1) in captured.err and "--allow-large" in captured.err


@pytest.mark.parametrize("argv", [
    ["solve", str(IMAGE)],
    ["solve", PAPER, "--set", 'loads=[{disk="tip", force=[1e300, 0, 0]}]'],
    ["ik", SINGLE, "--target=0,0,0.2", "--stroke=nan"],
], ids=["image", "force-1e300", "stroke-nan"])
def test_bad_input_in_a_process_prints_one_line_and_no_traceback(argv) -> None:
    run = subprocess.run([sys.executable, "-m", "rodbot.cli", *argv], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("rodbot: invalid problem: ")


def test_python_api_gets_the_geometry_checks() -> None:
    from rodbot import ActuationRods, Material, Module, Robot, RodSection
    from rodbot.description.robot import holes_on_circle

    niti = Material.from_poisson_ratio("niti", 150e9, 0.33, 6800.0)
    rods = ActuationRods(RodSection(1e-3, niti), holes_on_circle(0.012, [0.0, 0.0, 2.0]),
                         holes_on_circle(0.012, [0.0, 0.0, 2.0]))
    with pytest.raises(ProblemError) as error:
        Robot((Module(0.24, 8, 0.0, 0.018, rods),), RodSection(1.5e-3, niti))
    assert error.value.field == "modules[0].rods.holes_base[1]" and "overlaps" in error.value.reason
    with pytest.raises(ProblemError, match="youngs_modulus"):
        Material("x", 1e300, 1e9, 0.0)


def test_bundled_files_pass_the_new_checks() -> None:
    for path in PROBLEMS.glob("*.toml"):
        load_problem(path)
