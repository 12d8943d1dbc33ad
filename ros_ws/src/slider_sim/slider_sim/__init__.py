"""Lockstep simulation of the belt-driven slider (paper eq. 1-4, Table 1)."""
