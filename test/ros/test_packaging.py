"""Packaging: a real `colcon build` gives the ament layout `ros2 run gear_kinematics node` uses.

ros2cli is not on PyPI, so the test resolves the executable the way `ros2 run` does
(ament_index_python's package prefix, then lib/<package>/<executable>) and runs it.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest
from ros_harness import node_process, probe, REPO, START_S
from sensor_msgs.msg import JointState

PACKAGE_FILES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'gear_kinematics',
                 'msg_configs')


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """A colcon workspace with this package built into install/."""
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'gear_kinematics'
    src.mkdir(parents=True)
    for name in PACKAGE_FILES:
        source = REPO / name
        if source.is_dir():
            shutil.copytree(source, src / name,
                            ignore=shutil.ignore_patterns('__pycache__', '*.egg-info'))
        else:
            shutil.copy2(source, src / name)
    env = {**os.environ, 'PATH': f'{Path(sys.executable).parent}:{os.environ["PATH"]}'}
    env.pop('GEAR_KINEMATICS_VENV_INSTALL', None)
    result = subprocess.run(['colcon', 'build', '--base-paths', 'src'], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout + result.stderr
    return ws


def _installed_env(ws: Path) -> dict[str, str]:
    prefix = ws / 'install' / 'gear_kinematics'
    site = next(prefix.glob('lib/python3*/site-packages'))
    return {
        'AMENT_PREFIX_PATH': os.pathsep.join(filter(None, [
            str(prefix), os.environ.get('AMENT_PREFIX_PATH', '')])),
        'PYTHONPATH': os.pathsep.join(filter(None, [str(site),
                                                    os.environ.get('PYTHONPATH', '')])),
    }


def test_no_node_script_shadows_nodejs():
    """`make setup` puts `gear-kinematics` in .venv/bin, and no script named `node`."""
    bin_dir = Path(sys.executable).parent
    assert (bin_dir / 'gear-kinematics').is_file()
    assert not (bin_dir / 'node').exists()


def test_colcon_layout(workspace):
    """The ament layout: marker, package.xml and config in share/, executables in lib/."""
    prefix = workspace / 'install' / 'gear_kinematics'
    assert (prefix / 'share/ament_index/resource_index/packages/gear_kinematics').is_file()
    assert (prefix / 'share/gear_kinematics/package.xml').is_file()
    assert (prefix / 'share/gear_kinematics/msg_configs/landing_gear.yaml').is_file()
    assert os.access(prefix / 'lib/gear_kinematics/node', os.X_OK)
    assert os.access(prefix / 'lib/gear_kinematics/managed_node', os.X_OK)
    for name in ('params.yaml', 'diagnostic_analyzers.yaml'):
        assert (prefix / 'share/gear_kinematics/msg_configs' / name).is_file()
    assert not (prefix / 'bin' / 'node').exists()


def test_ros2_run_resolution_starts_and_stops(workspace, tmp_path):
    """`ros2 run gear_kinematics node`: found via ament_index_python, starts, publishes, stops.

    The installed node must load its default geometry from the installed share directory.
    It stops sooner than it took to start (a bound relative to this run).
    """
    env = _installed_env(workspace)
    finder = subprocess.run(
        [sys.executable, '-c', 'from ament_index_python.packages import get_package_prefix;'
         'print(get_package_prefix("gear_kinematics"))'],
        env={**os.environ, **env}, capture_output=True, text=True, check=True)
    executable = Path(finder.stdout.strip()) / 'lib' / 'gear_kinematics' / 'node'
    assert executable.is_file() and os.access(executable, os.X_OK)
    with probe() as p, node_process(tmp_path, {'rate_hz': 50.0}, command=[str(executable)],
                                    env=env) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) > 3, START_S), node.output()
        started_s = time.monotonic() - node.started
        code, took = node.stop(signal.SIGINT)
        out = node.output()
    assert code == 0 and took < started_s, (took, started_s)
    installed_config = workspace / 'install/gear_kinematics/share/gear_kinematics/msg_configs'
    assert str(installed_config / 'landing_gear.yaml') in out
