"""ROS 2 names the CLI checks and offers as defaults, without loading the middleware."""

from __future__ import annotations

__all__ = ["TRAJECTORY_TOPIC", "is_ros2_name"]

# what ros2_control's JTC listens to
TRAJECTORY_TOPIC = "/joint_trajectory_controller/joint_trajectory"


def is_ros2_name(name: str) -> bool:
    """A fully qualified ROS 2 name (``/joint_states``, ``/arm/joint_trajectory``; ``/``, the root):
    one the graph can carry, and one a key or token holds unchanged."""
    return (
        name.startswith("/")
        and "//" not in name
        and (name == "/" or not name.endswith("/"))
        and all(c.isalnum() or c in "/_~" for c in name)
    )
