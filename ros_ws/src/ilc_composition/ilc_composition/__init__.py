"""Composed hosts: several ilc-motion nodes in one process (manual composition).

Importing this package imports no ROS: the orchestrator reads :data:`LOCKSTEP_HOST`
to know what the ``lockstep_host`` executable runs.
"""

#: Executable ``lockstep_host`` of this package: the graph's node names it runs, in order.
LOCKSTEP_HOST: tuple[str, ...] = ('slider_sim', 'pd_controller')
#: The third node of ``lockstep_host``: it sends the hosted nodes' state and command
#: samples to the bag recorder in batches (:mod:`ilc_composition.record_tap`).
RECORD_TAP = 'record_tap'
#: Every node name the ``lockstep_host`` process runs.
LOCKSTEP_HOST_PROCESS: tuple[str, ...] = LOCKSTEP_HOST + (RECORD_TAP,)
