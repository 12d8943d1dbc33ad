"""Orchestration, recording and analysis tools for ilc-motion (run outside the nodes)."""
