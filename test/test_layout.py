"""The package's layout holds: tiers in one direction, one home per dependency.

Read from the source with :mod:`ast` (function-level imports included), so a lazy import
that crosses a tier is caught too. The tiers, lowest first::

    model -> wire -> bag -> ros -> offline -> rig -> cli

(presentation.py, the colours and sizes of the markers and the live view, just above model:
it reads the topology and the geometry alone; bag below ros because the node records;
offline above ros because it reads the statuses' names and levels from ros/diagnostics.py,
which imports no rclpy).
"""

from __future__ import annotations

import ast
from pathlib import Path
import sys

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / 'gear_kinematics'
TIERS = ('errors', 'model', 'presentation', 'wire', 'bag', 'ros', 'offline', 'rig', 'cli')
MODULES = sorted(PACKAGE.rglob('*.py'))
MAX_LINES = 600


def _tier(path: Path) -> str:
    parts = path.relative_to(PACKAGE).parts
    return parts[0] if len(parts) > 1 else path.stem


def _imports(path: Path) -> list[str]:
    names: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.append(node.module)
    return names


def _top(name: str) -> str:
    return name.split('.')[0]


def _where(path: Path) -> str:
    return str(path.relative_to(PACKAGE))


@pytest.mark.parametrize('path', MODULES, ids=_where)
def test_imports_go_down_the_tiers(path):
    """A module imports only from its own tier or a lower one."""
    tier = _tier(path)
    if tier == '__init__':
        allowed = {'errors', 'model'}
    else:
        allowed = set(TIERS[:TIERS.index(tier) + 1])
    for name in _imports(path):
        parts = name.split('.')
        if parts[0] == 'gear_kinematics' and len(parts) > 1:
            assert parts[1] in allowed, f'{_where(path)} imports {name}'


@pytest.mark.parametrize('path', MODULES, ids=_where)
def test_each_dependency_has_one_home(path):
    """Each of rclpy, mcap, matplotlib and ruamel.yaml is imported in its own tier only.

    rclpy only in ros/ and rig/, mcap only in bag/, matplotlib only in figures.py, ruamel.yaml
    (the geometry file's parser) only in model/config.py, and the model on numpy, yaml, that
    parser and the standard library alone; ament_index_python, ROS's standard
    lookup of an installed package's share directory (no ROS runtime), is imported lazily
    by model/config.py to find the installed geometry file, and only when the source tree's
    is not there.
    """
    where, tier = _where(path), _tier(path)
    third_party = {_top(n) for n in _imports(path)} - set(sys.stdlib_module_names) - {
        'gear_kinematics'}
    if 'rclpy' in third_party:
        assert tier in ('ros', 'rig'), where
    if 'mcap' in third_party:
        assert tier == 'bag', where
    if 'matplotlib' in third_party:
        assert where == 'offline/figures.py', where
    if 'ruamel' in third_party:
        assert where == 'model/config.py', where
    if tier == 'model':
        packaged = {'ament_index_python', 'ruamel'} if where == 'model/config.py' else set()
        assert third_party <= {'numpy', 'yaml'} | packaged, (where, third_party)


@pytest.mark.parametrize('path', MODULES, ids=_where)
def test_no_module_is_longer_than_600_lines(path):
    """Each module stays readable in one sitting (at most 600 lines)."""
    assert len(path.read_text().splitlines()) <= MAX_LINES, _where(path)


def test_error_classes_live_in_errors_py():
    """One module of error classes, rooted at GearKinematicsError."""
    for path in MODULES:
        if path.name == 'errors.py':
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases = {getattr(b, 'id', getattr(b, 'attr', '')) for b in node.bases}
                assert not any(b.endswith(('Error', 'Exception')) for b in bases), \
                    f'{_where(path)}: class {node.name}'


def test_no_private_api_of_the_libraries_nor_process_wide_switches():
    """None of these remain anywhere in the package."""
    for path in MODULES:
        text = path.read_text()
        for banned in ('_parameter_overrides', 'setswitchinterval', '._parameters',
                       'getsize_cdr_to_ros1'):
            assert banned not in text, f'{_where(path)}: {banned}'


def test_rclpy_wait_set_used_in_one_place():
    """The input loop is the one user of rclpy's implementation (no public wait set)."""
    users = [_where(path) for path in MODULES if 'rclpy_implementation' in path.read_text()]
    assert users == ['ros/input_loop.py']
