"""Shared fixtures."""

import pytest

from cdpr_drake.model import registry as blocks


@pytest.fixture
def clean_registry():
    """The block registry as it was before the test (it is process-wide)."""
    before = {name: dict(slot._registrations) for name, slot in blocks.SLOTS.items()}
    yield
    for name, slot in blocks.SLOTS.items():
        if slot._registrations != before[name]:
            slot._registrations.clear()
            slot._registrations.update(before[name])


# ---- simulated runs shared by the tests of a session --------------------------------------

@pytest.fixture(scope="session")
def quick_experiment(tmp_path_factory):
    """`cdpr-drake run --quick` into a session folder: (its folder, its summary). The README's
    results and balance tables are renderings of this summary."""
    from cdpr_drake.studies.experiment import run_paper_experiment

    out = tmp_path_factory.mktemp("quick_experiment")
    return out, run_paper_experiment(str(out), quick=True, echo=None)
