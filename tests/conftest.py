"""Test-run settings: a compilation cache of this run's own (shared with the processes the
tests start and, under pytest-xdist, with every worker of the run, so that each program
compiles once per run; removed at the end)."""

import os
import shutil
import tempfile

import pytest

# xdist's workers inherit the folder from the process that starts them.
_WORKER = "PYTEST_XDIST_WORKER" in os.environ
if not _WORKER:
    os.environ["DIFFWHEEL_CACHE_DIR"] = tempfile.mkdtemp(prefix="diffwheel-test-cache-")


def pytest_unconfigure(config):
    if not _WORKER:
        shutil.rmtree(os.environ["DIFFWHEEL_CACHE_DIR"], ignore_errors=True)


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (`--dist loadgroup`, pyproject.toml): a test file's tests run on
    one worker, so that its module fixtures (compiled programs) are made once; each notebook
    is a group of its own, so that the notebooks spread over the workers. The notebooks,
    the longest tests, go first, so that no worker is left with one at the end."""
    for item in items:
        notebook = item.module.__name__ == "test_notebooks"
        item.add_marker(pytest.mark.xdist_group(item.nodeid if notebook else item.module.__name__))
    items.sort(key=lambda item: item.module.__name__ != "test_notebooks")
