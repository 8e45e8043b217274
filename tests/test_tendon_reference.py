"""rodbot's tendon models against an independent shooting oracle, on the published reference robots.

The oracle (tests/tendon_reference.py) solves the subsegment (per-disk) model of
the TDCR benchmark suite and the Rucker-Webster continuous model from the
papers' equations by shooting with RK4 / DOP853; it shares no code with rodbot.
Its tip poses are stored in tests/golden/tendon_reference.json
(``python -m tests.tendon_reference`` writes them; the slow test below checks
that the stored values are what the oracle gives). rodbot solves the bundled
problem files through the command line and its JSON result, as a user would
(docs/tendons.md, "Reproducing the reference cases").

Observed: rodbot's tips within 1e-10 m of the oracle in every case, with the
default discretisation (16 elements per robot length, degree 4).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rodbot.cli import main
from tests.factories import PROBLEMS
from tests.tendon_reference import CASES, ContinuousModel, SubsegmentModel, benchmark_suite_robot, till_robot

GOLDEN = json.loads((Path(__file__).resolve().parent / "golden" / "tendon_reference.json").read_text())
TOLERANCE = 1e-8  # m; the check is 1e-5 m on tip positions


@pytest.mark.parametrize("name", list(CASES))
def test_rodbot_solve_matches_the_reference_tip(name: str, tmp_path) -> None:
    _, problem, overrides = CASES[name]
    out = tmp_path / "result.json"
    sets = [arg for override in overrides for arg in ("--set", override)]
    assert main(["solve", str(PROBLEMS / problem), *sets, "--no-stability", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["success"], result["message"]
    reference = GOLDEN[name]
    np.testing.assert_allclose(result["tip_position"], reference["tip_position"], rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(result["tip_rotation"], reference["tip_rotation"], rtol=0, atol=TOLERANCE / 0.1)


def test_the_disk_force_convention_matters_beyond_the_check() -> None:
    # the suite's disk-plane force and a frictionless hole's resultant put the tip 0.12 mm apart,
    # ten times the check's tolerance: the convention is a model option, not a detail
    gap = np.subtract(GOLDEN["suite_per_disk"]["tip_position"], GOLDEN["suite_per_disk_resultant"]["tip_position"])
    assert 1e-4 < np.linalg.norm(gap) < 2e-4


@pytest.mark.slow  # six shooting solves of the oracle, about a minute
@pytest.mark.parametrize("name", list(CASES))
def test_stored_reference_tips_are_the_oracles(name: str) -> None:
    position, rotation = CASES[name][0]()
    np.testing.assert_allclose(position, GOLDEN[name]["tip_position"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(rotation, GOLDEN[name]["tip_rotation"], rtol=0, atol=1e-10)


@pytest.mark.slow  # oracle self-checks: RK4 step halving, and the continuous model's tendon block
def test_reference_integration_is_converged_and_its_linear_system_matters() -> None:
    # observed: 20 RK4 steps per subsegment put the tip 5.7e-10 m from 40 steps, so 40 are within
    # about 4e-11 m (fourth order), far below the 1e-8 m asked of rodbot
    coarse = SubsegmentModel(benchmark_suite_robot(), disk_plane=True, steps=20).solve()[0]
    assert np.linalg.norm(coarse - GOLDEN["suite_per_disk"]["tip_position"]) < 1e-9
    # Till's MATLAB script adds K_se, not the tendon's A_i, to the top-left block for every tendon
    # (his C++ version adds A_i, as the paper): that divides the backbone's weight's effect on n'
    # by five and moves the tip by 9 mm. rodbot and this oracle follow the paper.
    variant = ContinuousModel(till_robot(), stiffness_per_tendon=True).solve()[0]
    gap = np.linalg.norm(variant - GOLDEN["till"]["tip_position"])
    assert 8e-3 < gap < 1e-2, gap
