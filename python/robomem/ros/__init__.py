"""robomem on a ROS 1 robot (rospy; Debian's packages, see docs/development.md).

Nothing here is imported by ``import robomem``: these modules need rospy and the
standard messages, which a ROS installation provides (for Debian, its own
``/usr/bin/python3``).

- :mod:`robomem.ros.recall_service`: recall as the standard ``nav_msgs/GetPlan``
  service (``python -m robomem.ros.recall_service _kb:=motions.sqlite ...``).
"""
