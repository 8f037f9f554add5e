"""Test-run settings: one compilation cache for the run (shared by the pytest-xdist
workers and the processes the tests start, so that each program compiles once per run;
JAX locks the bounded cache that `enable_cache` sets, so workers may share it; made by the
first process, inherited by the workers, removed by it at the end). The command line's
resident server is off, so that each command a test runs is a process of its own and
none outlives the run; test_server.py switches it on for its own tests."""

import os
import shutil
import tempfile

import pytest

_OWN_CACHE = "DIFFWHEEL_TEST_CACHE" not in os.environ
if _OWN_CACHE:
    os.environ["DIFFWHEEL_TEST_CACHE"] = tempfile.mkdtemp(prefix="diffwheel-test-cache-")
_CACHE = os.environ["DIFFWHEEL_TEST_CACHE"]
os.environ["DIFFWHEEL_CACHE_DIR"] = _CACHE
os.environ["DIFFWHEEL_SERVER"] = "off"

import diffwheel  # noqa: E402  (after the settings above, which it reads)

diffwheel.enable_cache()  # the tests' own programs too: importing diffwheel leaves the cache off


def pytest_unconfigure(config):
    if _OWN_CACHE:
        shutil.rmtree(_CACHE, ignore_errors=True)


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (`--dist loadgroup`, pyproject.toml): a test file's tests run on
    one worker, so that its module fixtures (compiled programs) are made once; each notebook
    is a group of its own, so that the notebooks spread over the workers. The notebooks,
    the longest tests, go first, then the files that take minutes on one worker (each
    compiles the mission or design programs several times), so that no worker is left
    with one of them at the end."""
    for item in items:
        notebook = item.module.__name__ == "test_notebooks"
        item.add_marker(pytest.mark.xdist_group(item.nodeid if notebook else item.module.__name__))
    items.sort(key=lambda item: (item.module.__name__ != "test_notebooks",
                                 item.module.__name__ not in _MINUTES_ON_ONE_WORKER))


_MINUTES_ON_ONE_WORKER = {"test_readme", "test_rover", "test_front", "test_sensitivity", "test_predict"}
