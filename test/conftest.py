"""Shared test set-up.

DDS isolation: every test session gets its own random ROS_DOMAIN_ID and discovery on
localhost only, set before anything imports rclpy, so that node processes started by the
tests (which inherit the environment) and the in-process probes see only each other.
"""

import os
import random

os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)
