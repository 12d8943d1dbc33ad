"""Composed hosts: several ilc-motion nodes in one process (manual composition).

Importing this package imports no ROS: the orchestrator reads :data:`LOCKSTEP_HOST`
to know what the ``lockstep_host`` executable runs.
"""
from ilc_motion_common import topics as _topics

#: Executable ``lockstep_host`` of this package: the graph's node names it runs, in order.
LOCKSTEP_HOST: tuple[str, ...] = ('slider_sim', 'pd_controller')
#: The third node of ``lockstep_host``: it sends the hosted nodes' state and command
#: samples to the bag recorder in batches (:mod:`ilc_composition.record_tap`).
RECORD_TAP = 'record_tap'
#: Every node name the ``lockstep_host`` process runs.
LOCKSTEP_HOST_PROCESS: tuple[str, ...] = LOCKSTEP_HOST + (RECORD_TAP,)
#: The hosted nodes' subscriptions ``lockstep_host`` replaces by in-process delivery
#: (:mod:`ilc_composition.intra_process`), as (node, topic): not in the graph.
IN_PROCESS_SUBSCRIPTIONS: tuple[tuple[str, str], ...] = (
    ('pd_controller', _topics.SLIDER_STATE), ('slider_sim', _topics.SLIDER_COMMAND))
