"""Child process of test_overload.py: publish actuator/length as fast as it can.

Sample i carries s = S0_M + i * STEP_M, so an answer names the sample it answers. Writes, at
the end, a JSON file: the count sent and the checkpoints (index, time_ns of the system clock)
taken every CHECK_EVERY samples, from which the test finds how many samples had been sent by
any instant.

    python flood_child.py SECONDS REPORT.json
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from gear_kinematics.wire.encode import float64_cdr

S0_M = 0.45
STEP_M = 1e-7
CHECK_EVERY = 64


def main() -> None:
    seconds = float(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('flood')
    pub = node.create_publisher(Float64, 'actuator/length',
                                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 60.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:  # the node
        time.sleep(0.01)
    time.sleep(0.5)
    checkpoints = []
    i = 0
    end = time.monotonic() + seconds
    while True:
        if i % CHECK_EVERY == 0:
            checkpoints.append((i, time.time_ns()))
            if time.monotonic() > end:
                break
        pub.publish(float64_cdr(S0_M + i * STEP_M))
        i += 1
    pub.wait_for_all_acked(Duration(seconds=30))  # reliable: the last samples get there
    with open(sys.argv[2], 'w') as report:
        json.dump({'sent': i, 'checkpoints': checkpoints}, report)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
