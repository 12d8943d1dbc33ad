"""The workspace's common test set-up (markers, localhost discovery: ilc_testing)."""
from ilc_testing.pytest_setup import *  # noqa: F401,F403
