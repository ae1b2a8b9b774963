"""robomem on a ROS 1 robot (rospy; Debian's packages, see docs/development.md).

Nothing here is imported by ``import robomem``: these modules need rospy and the
standard messages, which a ROS installation provides (for Debian, its own
``/usr/bin/python3``).

- :mod:`robomem.ros.recall_service`: recall as the standard ``nav_msgs/GetPlan``
  service (``robomem ros serve``);
- :mod:`robomem.ros.record`: episodes recorded live from ``/tf`` and task events
  (``robomem ros record``), by :mod:`robomem.ros.recorder` (which needs no ROS).
"""
