"""Shared test set-up.

DDS isolation: every test session (every xdist worker) gets its own random ROS_DOMAIN_ID
and discovery on localhost only, set before anything imports rclpy, so that node processes
started by the tests (which inherit the environment) and the in-process probes see only each
other.
"""

import os
import random

# Under pytest-xdist (`make test` runs two workers) the controller draws a base that its
# workers inherit, and worker gwN takes base + N: the workers never share a domain either.
_BASE = int(os.environ.setdefault('GEAR_KINEMATICS_TEST_DOMAIN_BASE',
                                  str(random.SystemRandom().randint(1, 90))))
_WORKER = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
os.environ['ROS_DOMAIN_ID'] = str(_BASE + int(_WORKER.removeprefix('gw')))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)
