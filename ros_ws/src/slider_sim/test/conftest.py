"""The workspace's common test set-up (markers, localhost discovery: ilc_testing)."""
from ilc_testing.pytest_setup import pytest_configure  # noqa: F401
