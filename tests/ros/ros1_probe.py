"""A ROS 1 listener for the tests, run as its own process (ROS 1 message packages must not
meet ROS 2's in the pytest process).

    python tests/ros/ros1_probe.py OUT.json SECONDS

Records /cmd_vel, /odom and /worminator/status (and the latched /worminator/cells) with
arrival times (time.time()) for SECONDS, writes them to OUT.json, and exits.
"""

from __future__ import annotations

import json
import sys
import threading
import time

from worminator.ros.ros1_import import import_rospy


def main() -> int:
    out_path, seconds = sys.argv[1], float(sys.argv[2])
    rospy = import_rospy()
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String

    rospy.init_node("worminator_test_probe", anonymous=True, disable_signals=True)
    lock = threading.Lock()
    rec: dict[str, list] = {"cmd_vel": [], "odom": [], "status": [], "cells": []}

    def add(key, value):
        with lock:
            rec[key].append([time.time(), value])

    rospy.Subscriber("/cmd_vel", Twist, lambda m: add("cmd_vel", [m.linear.x, m.angular.z]), queue_size=100)
    rospy.Subscriber("/odom", Odometry, lambda m: add("odom", [m.pose.pose.position.x, m.pose.pose.position.y,
                                                               m.pose.pose.orientation.z, m.pose.pose.orientation.w]),
                     queue_size=100)
    rospy.Subscriber("/worminator/status", String, lambda m: add("status", json.loads(m.data)), queue_size=100)
    rospy.Subscriber("/worminator/cells", String, lambda m: add("cells", json.loads(m.data)), queue_size=1)
    print("probe ready", flush=True)
    time.sleep(seconds)
    with lock, open(out_path, "w", encoding="utf-8") as fh:
        json.dump(rec, fh)
    rospy.signal_shutdown("done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
