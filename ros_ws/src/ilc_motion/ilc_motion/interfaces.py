"""The ilc_interfaces message definitions for rosbags (writing bags that embed them).

rosbags' built-in ``ROS2_JAZZY`` typestore knows the standard messages only; a bag
writer needs the ``ilc_interfaces`` definitions too, to embed them as ``ros2msg``
schemas. They are read here from the ``.msg`` files the built package installs
(``<prefix>/share/ilc_interfaces/msg``, found through the ament index), so the
package's sources stay their only home. No rclpy import.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ['PACKAGE', 'msg_dir', 'interface_types', 'typestore']

PACKAGE = 'ilc_interfaces'


def msg_dir() -> Path:
    """``share/ilc_interfaces/msg`` of the built package (ament index lookup).

    Raises:
        LookupError: the package is not built / not on ``AMENT_PREFIX_PATH``.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        return Path(get_package_share_directory(PACKAGE)) / 'msg'
    except PackageNotFoundError as exc:
        raise LookupError(f'{PACKAGE} is not built or not sourced (colcon build in ros_ws, '
                          f'then scripts/ros_env.sh): {exc}') from None


def interface_types(folder: Path | None = None) -> dict[str, Any]:
    """Rosbags type definitions of every ``ilc_interfaces/msg/*`` (``'pkg/msg/Name'`` keys)."""
    from rosbags.typesys import get_types_from_msg
    folder = msg_dir() if folder is None else folder
    types: dict[str, Any] = {}
    for path in sorted(folder.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(encoding='utf-8'),
                                        f'{PACKAGE}/msg/{path.stem}'))
    if not types:
        raise LookupError(f'no .msg files in {folder}')
    return types


def typestore(folder: Path | None = None) -> Any:
    """Rosbags ``ROS2_JAZZY`` typestore with the ilc_interfaces messages registered."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(interface_types(folder))
    return store
