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
