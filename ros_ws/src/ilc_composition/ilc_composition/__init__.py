"""Composed hosts: several ilc-motion nodes in one process (manual composition).

Importing this package imports no ROS: the orchestrator reads :data:`LOCKSTEP_HOST`
to know what the ``lockstep_host`` executable runs.
"""

#: Executable ``lockstep_host`` of this package: the node names it runs, in order.
LOCKSTEP_HOST: tuple[str, ...] = ('slider_sim', 'pd_controller')
