"""Shared fixtures, and the order in which the two pytest-xdist workers take the files."""

import sys

import pytest

from cdpr_drake.model import registry as blocks
from cdpr_drake.scenario import plugins

# `--dist loadfile` hands out whole files in collection order (`--no-loadscope-reorder`), so
# the files that cost the most (CPU seconds, their child processes included, or waits on a
# browser) are collected first: the run then ends on small files on both workers, not on
# one worker alone with a long one. Files not named keep their order, after these.
RUN_FIRST = ("test_sweep.py", "test_browser.py", "test_bench.py", "test_numba_cache.py",
             "test_tunnel_test.py", "test_experiment.py", "test_readme.py", "test_run_folder.py",
             "test_plots.py", "test_run_interrupted.py", "test_survivability.py",
             "test_examples.py", "test_unstable_run.py", "test_closed_loop.py", "test_cli.py",
             "test_analysis_figures.py",
             # numba compiles the batch kernels here on a fresh clone (seconds each)
             "test_batch.py", "test_formulas.py", "test_api_checks.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(RUN_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: files stay whole


@pytest.fixture
def clean_registry():
    """The block registry, and the plug-in files imported, as they were before the test (both
    are process-wide: a plug-in file is imported once per process and registers its blocks
    then, so a plug-in the test imported is forgotten with its blocks)."""
    before = {name: dict(slot._registrations) for name, slot in blocks.SLOTS.items()}
    imported = dict(plugins._BY_REALPATH)
    yield
    for name, slot in blocks.SLOTS.items():
        # The library's own blocks stay: a module of the package imported for the first time
        # during the test registered them once, and it is not imported again.
        kept = dict(before[name])
        kept.update({tag: reg for tag, reg in slot._registrations.items()
                     if tag not in kept and reg.config_type.__module__.startswith("cdpr_drake.")})
        if slot._registrations != kept:
            slot._registrations.clear()
            slot._registrations.update(kept)
    for real, module in list(plugins._BY_REALPATH.items()):
        if imported.get(real) is not module:
            del plugins._BY_REALPATH[real]
            if sys.modules.get(module.__name__) is module:
                del sys.modules[module.__name__]


# ---- simulated runs shared by every test of one pytest process -----------------------------

@pytest.fixture(scope="session")
def quick_experiment(tmp_path_factory):
    """`cdpr-drake run --quick` into one folder for the process: (its folder, its summary).
    The README's results and balance tables are renderings of this summary."""
    from cdpr_drake.studies.experiment import run_paper_experiment

    out = tmp_path_factory.mktemp("quick_experiment")
    return out, run_paper_experiment(str(out), quick=True, echo=None)
