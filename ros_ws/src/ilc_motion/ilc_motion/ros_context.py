"""A ROS context of this process (rclpy, imported when called).

Every context the experiment side makes comes from :func:`new_context`, so that the
DDS partition it is made in is recorded (:func:`.dds_partition.note_context`: Fast DDS
reads its profile once per process, at its first participant).
"""
from __future__ import annotations

from typing import Any


def new_context(domain_id: int) -> Any:
    """An initialised rclpy context on ROS_DOMAIN_ID ``domain_id``, without rclpy's
    signal handlers (the caller stops it: ``rclpy.try_shutdown(context=...)``).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .dds_partition import note_context
    note_context()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    return context
