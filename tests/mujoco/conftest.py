"""Fixtures of the MuJoCo oracle tests (helpers live in oracle_helpers.py)."""

from __future__ import annotations

import pytest
from oracle_helpers import TASKS


@pytest.fixture(params=TASKS)
def task(request) -> str:
    return request.param
