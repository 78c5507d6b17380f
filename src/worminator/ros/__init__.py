"""ROS 2 (rclpy) and ROS 1 (rospy) front ends: a connectome brain node and a simulator node.

Nothing in this package imports a middleware at import time: ``worminator.ros.ros2`` imports
rclpy and ``worminator.ros.ros1`` imports rospy (through
:mod:`worminator.ros.ros1_import`) when a node starts. The middleware-independent parts
(scan preprocessing, watchdog, latency statistics, the brain and simulator cores) live in
their own modules and are tested without ROS.

See ``docs/ros.md``.
"""
