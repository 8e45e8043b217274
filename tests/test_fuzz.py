"""Fuzzing of the problem-file reader, the waypoint reader and the command line.

Every generated input either loads or ends in a :class:`ProblemError` naming a
field (exit code 2 at the command line); no other exception, and no NLP is
built (a valid command line stops at the build, which these tests forbid).
"""

from __future__ import annotations

import copy
import io
import math
import sys
from pathlib import Path
from contextlib import redirect_stderr, redirect_stdout
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rodbot import ProblemError, load_problem, problem_from_dict
from rodbot.cli import main
from rodbot.description.waypoints import read_waypoints
from rodbot.formulation import statics_nlp
from tests.factories import PROBLEMS

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

FILES = sorted(PROBLEMS.glob("*.toml"))
RAW = {path.name: tomllib.loads(path.read_text()) for path in FILES}
FUZZ = settings(derandomize=True, deadline=None, max_examples=150,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


class WouldBuild(Exception):
    """Raised instead of building an NLP: the input passed every check."""


@pytest.fixture(autouse=True)
def no_nlp(monkeypatch) -> None:
    def refuse(*args, **kwargs):
        raise WouldBuild

    monkeypatch.setattr(statics_nlp.StaticsNLP, "__init__", refuse)


def paths_of(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a parsed TOML document, tables and arrays included."""
    found = [prefix] if prefix else []
    if isinstance(node, dict):
        for key, value in node.items():
            found += paths_of(value, prefix + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            found += paths_of(value, prefix + (i,))
    return found


PATHS = [(name, path) for name, raw in RAW.items() for path in paths_of(raw)]

# (python value, its TOML text) pairs: wrong types, signs, magnitudes, shapes
VALUES = [(-1.0, "-1.0"), (0, "0"), (0.0, "0.0"), (1e300, "1e300"), (-1e300, "-1e300"), (1e-300, "1e-300"),
          (math.nan, "nan"), (math.inf, "inf"), (-math.inf, "-inf"), ("text", '"text"'), (True, "true"),
          ([], "[]"), ([1, 2], "[1, 2]"), ([[0.5, 0.0]], "[[0.5, 0.0]]"), ({}, "{}"), (10**30, "1" + "0" * 30),
          (10**12, "1000000000000"), (3, "3"), (2.5, "2.5"), ("tip", '"tip"'), ([1e300, 0, 0], "[1e300, 0, 0]"),
          ([0, 0, 0], "[0, 0, 0]"), ([[0.0, 0.0]] * 3, "[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]"),
          ({"a": 1}, "{a = 1}")]


def dotted(path: tuple) -> str:
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


def mutate(raw: dict, path: tuple, value: Any, delete: bool) -> dict:
    data = copy.deepcopy(raw)
    node = data
    for part in path[:-1]:
        node = node[part]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = copy.deepcopy(value)
    return data


def assert_named(error: ProblemError) -> None:
    assert error.field and error.reason
    assert str(error) == f"{error.field}: {error.reason}"


@FUZZ
@given(st.sampled_from(PATHS), st.sampled_from(VALUES), st.booleans())
def test_mutated_problem_files_load_or_name_a_field(target, value, delete) -> None:
    name, path = target
    try:
        problem_from_dict(mutate(RAW[name], path, value[0], delete))
    except ProblemError as error:
        assert_named(error)


@FUZZ
@given(st.sampled_from(PATHS), st.lists(st.sampled_from(PATHS), min_size=1, max_size=4), st.sampled_from(VALUES))
def test_several_mutations_load_or_name_a_field(first, more, value) -> None:
    name, path = first
    data = mutate(RAW[name], path, value[0], False)
    for other_name, other in more:
        if other_name == name:
            try:
                data = mutate(data, other, value[0], True)
            except (KeyError, IndexError, TypeError):
                pass  # an earlier mutation removed its parent
    try:
        problem_from_dict(data)
    except ProblemError as error:
        assert_named(error)


@FUZZ
@given(st.sampled_from(FILES), st.sampled_from([dotted(p) for _, p in PATHS] + ["", "a..b", "x[", "loads[z]"]),
       st.sampled_from(VALUES))
def test_command_line_overrides_fail_before_the_build(tmp_path_factory, file, key, value) -> None:
    setting = f"{key}={value[1]}"
    try:
        load_problem(file, [setting])
    except ProblemError as error:
        assert_named(error)
        err = io.StringIO()
        with redirect_stderr(err), redirect_stdout(io.StringIO()):
            code = main(["solve", str(file), "--set", setting])
        assert code == 2
        assert err.getvalue() == f"rodbot: invalid problem: {error}\n"


@FUZZ
@given(st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_random_files_never_raise_anything_else(tmp_path_factory, content) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "p.toml"
    path.write_bytes(content)
    try:
        load_problem(path)
    except ProblemError as error:
        assert_named(error)


@FUZZ
@given(st.binary(max_size=200) | st.lists(st.sampled_from(["rod_1_1", "rod_1_2", "rod_1_3", "tip_fx", "0", "1e300",
                                                           "nan", "x", "", ",", "\n", "#", '"', "-0.01"]),
                                          max_size=30).map(lambda parts: "".join(parts).encode()))
def test_random_waypoint_files_never_raise_anything_else(tmp_path_factory, content) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "W.csv"
    path.write_bytes(content)
    try:
        waypoints = read_waypoints(path, ["rod_1_1", "rod_1_2", "rod_1_3"])
    except ProblemError as error:
        assert_named(error)
    else:
        assert waypoints.length_changes.shape[1] == 3


TOKENS = ["solve", "ik", "path", str(FILES[0]), str(PROBLEMS / "single_module.toml"), "/", "/dev/null",
          str(PROBLEMS / "push_pull_cycle.csv"), "--target=0,0,0.2", "--target=nan,0,0", "--target=1,2",
          "--orientation=0,0,1e300", "--stroke", "--force-limit", "0", "-1", "nan", "inf", "1e300", "0.01",
          "--waypoints", "--substeps", "--set", "modules[0].disks=0", "loads[0].mass=1e300", "--json", "--plot",
          "--csv", "out.xyz", "missing/out.json", "out.png", "--no-stability", "--method", "shooting", "--allow-large"]


@settings(derandomize=True, deadline=None, max_examples=200,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.sampled_from(TOKENS), min_size=0, max_size=8))
def test_random_argument_lists(tmp_path_factory, argv) -> None:
    import os

    here = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("cwd"))
    err = io.StringIO()
    try:
        with redirect_stderr(err), redirect_stdout(io.StringIO()):
            code = main(argv)
    except SystemExit as stop:  # argparse: usage errors name the argument
        assert stop.code in (0, 2)
        return
    except WouldBuild:
        return  # valid: it got as far as building the NLP
    finally:
        os.chdir(here)
    assert code == 2, err.getvalue()
    message = err.getvalue()
    assert message.startswith("rodbot: invalid problem: ") and message.count("\n") == 1, message
    field = message.removeprefix("rodbot: invalid problem: ").partition(": ")[0]
    assert field.strip()


@pytest.mark.slow  # a cold solve at the largest accepted load (about 8 s)
def test_a_load_at_the_accepted_limit_solves_without_warnings(capfd, monkeypatch) -> None:
    """1e6 N, the largest accepted load, reaches the solver; Ipopt may fail, but quietly (exit 0 or 1)."""
    monkeypatch.undo()  # this one builds its NLP
    code = main(["solve", str(PROBLEMS / "cantilever.toml"), "--set", "loads[0].force=[1e6, 0, 0]",
                 "--no-stability"])
    captured = capfd.readouterr()
    assert code in (0, 1)
    assert captured.err == ""
