"""The one rule for a test whose optional requirement is missing: fail under CI=true (CI installs it), else skip loudly."""

from __future__ import annotations

import os
import sys
import warnings

import pytest


def skip_or_fail(reason: str) -> None:
    """Fail under CI=true, where every optional requirement is installed; elsewhere skip with a
    warning and a line on stderr, so a run without it says what it did not test."""
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI=true and {reason}")
    warnings.warn(reason)
    print(f"\n*** WARNING: {reason} ***\n", file=sys.stderr)
    pytest.skip(reason)
