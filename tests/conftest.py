"""Suite-wide pytest configuration.

The default run (``pytest -q``, the README's command) leaves out the tests marked
``@pytest.mark.slow`` (``addopts = "-m 'not slow'"`` in pyproject.toml); ``pytest -m slow`` runs
only those, ``pytest -m ''`` everything (``.ci/run`` runs both halves). A test named by its node id
(``pytest tests/test_x.py::test_y``) runs whatever its marks: naming it is asking for it.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import pytest

DEFAULT_MARKEXPR = "not slow"

try:  # hypothesis is in the test extras; without it only the fuzz tests are affected
    from hypothesis import HealthCheck, settings
except ImportError:  # pragma: no cover
    settings = None

if settings is not None:
    # The machines that run this suite are small and shared: a per-example deadline measures the
    # load, not the code. "ci" also derandomises, so a failure reproduces from the log alone.
    settings.register_profile("default", deadline=None, print_blob=True)
    settings.register_profile("ci", deadline=None, print_blob=True, derandomize=True,
                              suppress_health_check=[HealthCheck.too_slow])
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


def pytest_configure(config: pytest.Config) -> None:
    # explicit node ids only (each names a test, not a file or folder): run them even if slow
    args = [str(a) for a in config.args]
    if config.option.markexpr == DEFAULT_MARKEXPR and args and all("::" in a for a in args):
        config.option.markexpr = ""


_slow_deselected: list[str] = []


def pytest_deselected(items: list[pytest.Item]) -> None:
    _slow_deselected.extend(item.nodeid for item in items if item.get_closest_marker("slow") is not None)


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    if _slow_deselected:
        terminalreporter.write_line(f"{len(_slow_deselected)} slow tests not run; run them with: pytest -m slow")


# The build cache (rodbot.formulation.build_cache) of this run: a fresh temporary folder, never the
# user's ~/.cache/rodbot. Set at import, before any test builds, so that sweep worker processes
# inherit it; builds are shared between the tests of one run and the folder is removed at exit.
_BUILD_CACHE = tempfile.mkdtemp(prefix="rodbot-test-cache-")
os.environ["RODBOT_CACHE_DIR"] = _BUILD_CACHE
os.environ.pop("RODBOT_NO_CACHE", None)
# no background compiles of the builds' Jacobians (minutes of CPU each); tests/test_build_cache.py
# compiles a small one itself
os.environ["RODBOT_NO_COMPILE"] = "1"
atexit.register(shutil.rmtree, _BUILD_CACHE, ignore_errors=True)
