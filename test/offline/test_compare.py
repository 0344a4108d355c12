"""`compare`: the cross-verification of Sections 2.3 and 3.3 against synthetic references.

Each reference is the model itself at GIM's instants (Table 2: "GIM 121 points", dt = 66.67 ms)
with known perturbations; the expected metrics are computed here by hand from Eqs. (30)-(33),
independently of gear_kinematics.offline.compare.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import gear_kinematics as gk
from gear_kinematics.cli.compare import format_comparison
from gear_kinematics.cli.main import main
from gear_kinematics.offline import compare
from gear_kinematics.offline.reference import (
    read_reference_bag,
    read_reference_csv,
    ReferenceSeries,
    ReferenceTable,
)

GEOMETRY = gk.load_geometry()
T_S = np.linspace(0.0, 8.0, 121)           # Table 2: GIM, 121 points over T = 8 s
SOLUTION = gk.solve(GEOMETRY, GEOMETRY.s_at(T_S), GEOMETRY.rate_mm_s, 0.0)
JOINTS = ('B', 'H', 'F')                   # Section 3.2: the three compared joints
METRIC_KEYS = {'rmse', 'emax', 'max_local_pct', 'mean_norm_pct', 'max_norm_pct'}


def model_columns(joint: str, signed: bool = False) -> dict[str, np.ndarray]:
    """Columns of the exact model at T_S; signed: velocity along the path tangent, like GIM."""
    pos = SOLUTION.position[joint]
    vel = SOLUTION.velocity[joint]
    if signed:
        centre = np.array(GEOMETRY.G_mm if joint == 'H' else GEOMETRY.C_mm)
        arm = pos - centre
        # Counter-clockwise tangent of the circle about the pivot: (-arm_y, arm_x) / |arm|.
        v = (vel[:, 1] * arm[:, 0] - vel[:, 0] * arm[:, 1]) / np.linalg.norm(arm, axis=1)
    else:
        v = np.linalg.norm(vel, axis=1)
    return {f'{joint}_x_mm': pos[:, 0].copy(), f'{joint}_y_mm': pos[:, 1].copy(),
            f'{joint}_v_mm_s': v, f'{joint}_a_mm_s2': np.linalg.norm(
                SOLUTION.acceleration[joint], axis=1)}


def gim_reference(signed: bool = False) -> dict[str, np.ndarray]:
    cols: dict[str, np.ndarray] = {'t_s': T_S.copy()}
    for p in JOINTS:
        cols.update(model_columns(p, signed))
    return cols


def gim_shift(v: np.ndarray) -> np.ndarray:
    """GIM's velocity export (Section 2.3): one sample late, with a null first value."""
    return np.concatenate([[np.nan], v[:-1]])


def table(cols: dict[str, np.ndarray]) -> ReferenceTable:
    series = {}
    for name, values in cols.items():
        if name != 't_s':
            joint, quantity = name.split('_')[:2]
            series[(joint, quantity)] = ReferenceSeries(values, np.isfinite(values))
    return ReferenceTable('memory', cols['t_s'], series)


def write_csv(path: Path, cols: dict[str, np.ndarray]) -> Path:
    names = list(cols)
    lines = [','.join(names)]
    for i in range(len(T_S)):
        lines.append(','.join('' if math.isnan(cols[n][i]) else repr(float(cols[n][i]))
                              for n in names))
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def hand_metrics(q_an: np.ndarray, q_num: np.ndarray) -> dict[str, float]:
    """Eqs. (30)-(33) written out, with no code shared with the module under test."""
    n = len(q_an)
    e = [abs(a - b) for a, b in zip(q_an, q_num, strict=True)]
    amplitude = max(abs(a) for a in q_an)
    local = [100.0 * ei / abs(a) for ei, a in zip(e, q_an, strict=True)]    # Eq. (32)
    norm = [100.0 * ei / amplitude for ei in e]                              # Eq. (33)
    return {'rmse': math.sqrt(sum(ei * ei for ei in e) / n),                 # Eq. (30)
            'emax': max(e),                                                  # Eq. (31)
            'max_local_pct': max(local), 'mean_local_pct': sum(local) / n,
            'mean_norm_pct': sum(norm) / n, 'max_norm_pct': max(norm)}


def assert_metrics(metrics: compare.Metrics, expected: dict[str, float]) -> None:
    for key, value in expected.items():
        assert getattr(metrics, key) == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_unperturbed_reference_has_zero_error() -> None:
    """The model against itself: every metric of Table 3 vanishes, no offset is found."""
    result = compare.compare_reference(GEOMETRY, table(gim_reference()))
    assert result.velocity_offset.offset == 0
    assert result.joints == JOINTS
    assert len(result.quantities) == 12                 # Table 3: 3 joints x 4 quantities
    for item in result.quantities:
        assert item.metrics.samples == 121
        assert item.metrics.rmse < 1e-9 and item.metrics.emax < 1e-9
        assert item.metrics.max_local_pct < 1e-9 and item.metrics.max_norm_pct < 1e-9


def test_constant_bias_metrics_match_eqs_30_to_33() -> None:
    """A constant bias of 0.1 mm on x_B: RMSE = e_max = 0.1 mm (Eqs. 30, 31), eps by hand."""
    cols = gim_reference()
    cols['B_x_mm'] = cols['B_x_mm'] + 0.1
    result = compare.compare_reference(GEOMETRY, table(cols), joints=['B'])
    item = result.get('B', 'x')
    assert item.metrics.rmse == pytest.approx(0.1)
    assert item.metrics.emax == pytest.approx(0.1)
    assert_metrics(item.metrics, hand_metrics(SOLUTION.position['B'][:, 0], cols['B_x_mm']))
    assert result.get('B', 'y').metrics.rmse < 1e-9


def test_sinusoid_metrics_match_eqs_30_to_33() -> None:
    """A sinusoid 0.5 sin(2 pi t / T) mm on y_F and 2 % of a_H: metrics by hand (Section 2.3)."""
    cols = gim_reference()
    cols['F_y_mm'] = cols['F_y_mm'] + 0.5 * np.sin(2.0 * np.pi * T_S / 8.0)
    cols['H_a_mm_s2'] = cols['H_a_mm_s2'] * (1.0 + 0.02 * np.cos(np.pi * T_S / 8.0))
    result = compare.compare_reference(GEOMETRY, table(cols))
    # Samples i = 0..120 span one period: the sum of sin^2 over them is exactly 60.
    assert result.get('F', 'y').metrics.rmse == pytest.approx(0.5 * math.sqrt(60.0 / 121.0))
    assert_metrics(result.get('F', 'y').metrics,
                   hand_metrics(SOLUTION.position['F'][:, 1], cols['F_y_mm']))
    a_h = np.linalg.norm(SOLUTION.acceleration['H'], axis=1)
    assert_metrics(result.get('H', 'a').metrics, hand_metrics(a_h, cols['H_a_mm_s2']))
    assert result.get('H', 'a').metrics.max_local_pct == pytest.approx(2.0)  # cos(0) = 1


def test_auto_offset_detects_gim_velocity_lag() -> None:
    """GIM's velocity lags one sample with a null first value: K = 1, the RMSE of B collapses.

    Section 2.3: the RMSE of B falls from 0.550 to 0.029 mm/s once the offset is removed; with
    a pure lag the model gives 0.56 mm/s before, and after it only the added wave remains.
    """
    cols = gim_reference()
    wave = 0.02 * np.sin(2.0 * np.pi * T_S / 2.0)      # a known residual, mm/s
    for p in JOINTS:
        cols[f'{p}_v_mm_s'] = gim_shift(cols[f'{p}_v_mm_s'] + wave)
    result = compare.compare_reference(GEOMETRY, table(cols))
    search = result.velocity_offset
    assert search.auto and search.joint == 'B' and search.offset == 1
    assert search.rmse_before_mm_s == pytest.approx(0.550, abs=0.02)   # Section 2.3
    assert search.rmse_before_mm_s / search.rmse_after_mm_s > 19.0     # Section 2.3: factor 19
    for p in JOINTS:
        item = result.get(p, 'v')
        # N = 120 for GIM (Section 2.3): the null first value and the lost last instant.
        assert item.metrics.samples == 120
        assert not item.valid[-1] and list(item.missing_t_s) == [0.0]
        speed = np.linalg.norm(SOLUTION.velocity[p], axis=1)[:-1]
        assert_metrics(item.metrics, hand_metrics(speed, speed + wave[:-1]))
    assert search.rmse_after_mm_s == pytest.approx(result.get('B', 'v').metrics.rmse)


def test_given_offset_and_no_offset() -> None:
    """`--velocity-offset N` applies N; 0 leaves GIM's lag in the metrics (Section 2.3)."""
    cols = gim_reference()
    cols['B_v_mm_s'] = gim_shift(cols['B_v_mm_s'])
    given = compare.compare_reference(GEOMETRY, table(cols), velocity_offset=1)
    assert given.velocity_offset.offset == 1 and not given.velocity_offset.auto
    assert given.get('B', 'v').metrics.rmse < 1e-9
    raw = compare.compare_reference(GEOMETRY, table(cols), velocity_offset=0)
    speed = np.linalg.norm(SOLUTION.velocity['B'], axis=1)
    assert_metrics(raw.get('B', 'v').metrics, hand_metrics(speed[1:], speed[:-1]))


def test_signed_tangent_velocity() -> None:
    """GIM's signed velocity along the path tangent changes sign at the reversal of H.

    Section 3.3: H reverses near t = 3.04 s. A signed reference is compared with the model's
    tangential velocity (one sign per joint), or as |v| on both sides with --abs-velocity.
    """
    cols = gim_reference(signed=True)
    for p in JOINTS:                          # GIM's tangent may point against the motion
        cols[f'{p}_v_mm_s'] = -cols[f'{p}_v_mm_s']
    v_h = cols['H_v_mm_s']
    reversal = T_S[np.flatnonzero(np.diff(np.sign(v_h)))[0]]
    assert 2.9 < reversal < 3.1                # Section 3.3: reversal of H at t = 3.04 s
    signed = compare.compare_reference(GEOMETRY, table(cols))
    assert signed.velocity_mode == {'B': 'tangent', 'H': 'tangent', 'F': 'tangent'}
    assert signed.velocity_sign == {'B': -1.0, 'H': -1.0, 'F': -1.0}
    assert signed.get('H', 'v').metrics.rmse < 1e-9
    assert np.all(signed.get('H', 'v').analytical == pytest.approx(v_h))
    folded = compare.compare_reference(GEOMETRY, table(cols), abs_velocity=True)
    assert folded.velocity_mode['H'] == 'abs'
    assert folded.get('H', 'v').metrics.rmse < 1e-9
    assert np.all(folded.get('H', 'v').reference >= 0.0)
    # A bias of the signed reference is seen as such, not folded at the reversal.
    cols['H_v_mm_s'] = v_h + 0.3
    biased = compare.compare_reference(GEOMETRY, table(cols), joints=['H'])
    assert biased.get('H', 'v').metrics.rmse == pytest.approx(0.3)
    assert biased.get('H', 'v').metrics.max_local_pct > 15.0   # ill-conditioned near zero


def test_speed_reference_is_not_signed() -> None:
    """A non-negative velocity column is a speed: compared with |v| (Section 2.3)."""
    result = compare.compare_reference(GEOMETRY, table(gim_reference()))
    assert set(result.velocity_mode.values()) == {'speed'}


def test_near_zero_analytical_values_have_no_local_error() -> None:
    """Eq. (32) is undefined where q_an = 0 (Section 2.3): such samples are excluded from eps_i."""
    q_an = np.array([0.0, 1.0, 2.0, -4.0])
    q_num = np.array([0.1, 1.1, 2.0, -4.0])
    m = compare.error_metrics(q_an, q_num, np.arange(4.0))
    assert m.local_excluded == 1
    assert m.max_local_pct == pytest.approx(10.0)                # 0.1 / 1.0
    assert m.mean_local_pct == pytest.approx(10.0 / 3.0)
    assert m.max_norm_pct == pytest.approx(2.5)                  # Eq. (33): 0.1 / 4
    assert m.t_emax_s in (0.0, 1.0)
    flat = compare.error_metrics(np.zeros(3), np.ones(3), np.arange(3.0))
    assert flat.max_local_pct is None and flat.max_norm_pct is None
    assert flat.rmse == pytest.approx(1.0)
    assert json.dumps(flat.json_dict())                          # None -> null, never NaN


def test_missing_cells_are_excluded_and_reported(tmp_path: Path) -> None:
    """Empty and 'nan' cells leave their quantity's metrics (N = 119), never a NaN."""
    cols = gim_reference()
    cols['H_x_mm'] = cols['H_x_mm'] + 0.2
    cols['H_x_mm'][[10, 50]] = np.nan
    path = write_csv(tmp_path / 'ref.csv', cols)
    text = path.read_text().splitlines()
    text[52] = text[52].replace(',,', ',nan,', 1)               # 'nan' spelled out too
    path.write_text('\n'.join(text) + '\n')
    result = compare.compare_reference(GEOMETRY, read_reference_csv(path))
    item = result.get('H', 'x')
    assert item.metrics.samples == 119
    assert list(item.missing_t_s) == pytest.approx([T_S[10], T_S[50]])
    assert item.metrics.rmse == pytest.approx(0.2)
    report = format_comparison(result)
    assert 'H position, X: 2 of 121 instants not compared' in report


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_json_keys(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`compare --json`: samples, velocity_offset and, per joint, the quantities present."""
    cols = gim_reference()
    for p in JOINTS:
        cols[f'{p}_v_mm_s'] = gim_shift(cols[f'{p}_v_mm_s'])
    del cols['F_a_mm_s2'], cols['F_v_mm_s']
    path = write_csv(tmp_path / 'gim.csv', cols)
    code, out, err = run(['compare', '--reference', str(path), '--json'], capsys)
    assert code == 0
    data = json.loads(out)
    assert list(data) == ['samples', 'velocity_offset', 'B', 'H', 'F']
    assert data['samples'] == 121 and data['velocity_offset'] == 1
    assert list(data['B']) == ['x', 'y', 'v', 'a'] and list(data['F']) == ['x', 'y']
    for joint in JOINTS:
        for metrics in data[joint].values():
            assert set(metrics) == METRIC_KEYS
            assert all(v < 1e-6 for v in metrics.values())
    assert 'B velocity: 1 of 121 instants not compared' in err


def test_cli_table_in_the_style_of_table_3(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Without --json: one row per joint and quantity, with the columns of Table 3."""
    cols = gim_reference()
    cols['B_v_mm_s'] = gim_shift(cols['B_v_mm_s'])
    path = write_csv(tmp_path / 'gim.csv', cols)
    code, out, _ = run(['compare', '--reference', str(path), '--joints', 'B,F'], capsys)
    assert code == 0
    assert 'Velocity column offset: 1 sample(s)' in out
    for header in ('RMSE', 'e_max', 'max eps_i %', 'mean eps_i %', 'max eps~ %'):
        assert header in out
    rows = [line for line in out.splitlines() if line[:1] in ('B', 'H', 'F')]
    assert [row.split()[0] for row in rows] == ['B'] * 4 + ['F'] * 4


def test_cli_abs_velocity(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`--abs-velocity` on a signed GIM export with its lag: |v| on both sides (Section 2.3)."""
    cols = gim_reference(signed=True)
    for p in JOINTS:
        cols[f'{p}_v_mm_s'] = gim_shift(cols[f'{p}_v_mm_s'])
    path = write_csv(tmp_path / 'gim.csv', cols)
    for extra in ([], ['--abs-velocity']):
        code, out, _ = run(['compare', '--reference', str(path), '--json'] + extra, capsys)
        data = json.loads(out)
        assert code == 0 and data['velocity_offset'] == 1
        assert all(data[p]['v']['rmse'] < 1e-9 for p in JOINTS)
    code, out, _ = run(['compare', '--reference', str(path), '--abs-velocity'], capsys)
    assert 'H velocity: |v| compared on both sides (--abs-velocity)' in out


@pytest.mark.parametrize(('edit', 'message'), [
    ('missing', 'cannot read'),
    ('no_t', 'no t_s column'),
    ('text', "line 5, column B_x_mm: expected a number, got 'abc'"),
    ('backwards', 't_s is not strictly increasing'),
    ('outside', 'outside the stroke'),
    ('joint', "unknown joint 'Z'"),
    ('absent', 'no column for joint D'),
    ('offset', '--velocity-offset: expected auto or a whole number'),
])
def test_cli_bad_input(edit: str, message: str, tmp_path: Path,
                       capsys: pytest.CaptureFixture[str]) -> None:
    """Bad references and options: one line on stderr, exit 2 (the CLI convention)."""
    cols = gim_reference()
    path = tmp_path / 'ref.csv'
    if edit == 'no_t':
        cols = {('time_s' if name == 't_s' else name): v for name, v in cols.items()}
    if edit == 'backwards':
        cols['t_s'][7] = cols['t_s'][5]
    if edit == 'outside':
        cols['t_s'] = cols['t_s'] + 0.5                            # Table 2: T = 8 s
    if edit != 'missing':
        write_csv(path, cols)
    if edit == 'text':
        lines = path.read_text().splitlines()
        cells = lines[4].split(',')
        cells[1] = 'abc'
        lines[4] = ','.join(cells)
        path.write_text('\n'.join(lines) + '\n')
    argv = ['compare', '--reference', str(path)]
    argv += {'joint': ['--joints', 'B,Z'], 'absent': ['--joints', 'B,D'],
             'offset': ['--velocity-offset', 'two']}.get(edit, [])
    code, out, err = run(argv, capsys)
    assert code == 2 and out == ''
    assert len(err.splitlines()) == 1
    assert err.startswith('gear-kinematics: error: ') and message in err


def write_bag(path: Path, t_s: np.ndarray, *, lead_joints: int = 0) -> None:
    """Record the model as the node publishes it: SI units, a length then the joints."""
    from mcap_ros2.writer import Writer
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    sol = gk.solve(GEOMETRY, GEOMETRY.s_at(t_s), GEOMETRY.rate_mm_s, 0.0)
    names = list(gk.MOBILE_JOINTS)
    with path.open('wb') as stream, Writer(stream) as writer:
        joints_schema = writer.register_msgdef(
            'trajectory_msgs/msg/MultiDOFJointTrajectory',
            store.generate_msgdef('trajectory_msgs/msg/MultiDOFJointTrajectory',
                                  ros_version=2)[0])
        length_schema = writer.register_msgdef(
            'std_msgs/msg/Float64',
            store.generate_msgdef('std_msgs/msg/Float64', ros_version=2)[0])

        def vec(v: np.ndarray) -> dict[str, float]:
            return {'x': float(v[0]) * 1e-3, 'y': float(v[1]) * 1e-3, 'z': 0.0}

        zero = {'x': 0.0, 'y': 0.0, 'z': 0.0}
        for i, t in enumerate(t_s):
            log_ns = int(1_000_000_000 + t * 1e9)
            point = {
                'transforms': [{'translation': vec(sol.position[p][i]),
                                'rotation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}
                               for p in names],
                'velocities': [{'linear': vec(sol.velocity[p][i]), 'angular': zero}
                               for p in names],
                'accelerations': [{'linear': vec(sol.acceleration[p][i]), 'angular': zero}
                                  for p in names],
                'time_from_start': {'sec': 0, 'nanosec': 0}}
            msg = {'header': {'stamp': {'sec': log_ns // 10 ** 9,
                                        'nanosec': log_ns % 10 ** 9}, 'frame_id': 'base'},
                   'joint_names': names, 'points': [point]}
            if i >= lead_joints:       # the first `lead_joints` have no length before them
                writer.write_message('actuator/length', length_schema,
                                     {'data': float(sol.s_mm[i]) * 1e-3}, log_time=log_ns,
                                     publish_time=log_ns)
            writer.write_message('mechanism/joints', joints_schema, msg, log_time=log_ns + 1000,
                                 publish_time=log_ns + 1000)


def test_bag_reference_round_trip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A recording of the exact model (SI, REP 103) compares with zero error (Section 3.3)."""
    bag = tmp_path / 'rec'
    bag.mkdir()
    t_s = np.linspace(0.0, 8.0, 41)
    write_bag(bag / 'rec_0.mcap', t_s, lead_joints=2)
    ref = read_reference_bag(bag, GEOMETRY)
    assert ref.joints == gk.MOBILE_JOINTS
    assert ref.t_s == pytest.approx(t_s[2:], abs=1e-9)    # joints before any length dropped
    result = compare.compare_reference(GEOMETRY, ref, joints=list(gk.MOBILE_JOINTS))
    assert result.velocity_offset.offset == 0
    for item in result.quantities:
        assert item.metrics.samples == 39
        assert item.metrics.rmse < 1e-6, (item.joint, item.quantity)
    code, out, err = run(['compare', '--reference', str(bag / 'rec_0.mcap'), '--json'], capsys)
    assert code == 0 and err == ''
    assert list(json.loads(out)) == ['samples', 'velocity_offset', 'B', 'H', 'F']


def test_cli_header_names_what_the_reference_holds(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A CSV's rows are reference instants; a recording's, recorded samples. --json as before."""
    csv = write_csv(tmp_path / 'gim.csv', gim_reference())
    bag = tmp_path / 'rec'
    bag.mkdir()
    write_bag(bag / 'rec_0.mcap', np.linspace(0.0, 8.0, 41), lead_joints=2)
    for reference, header in ((csv, '121 reference instants, t = 0.000-8.000 s'),
                              (bag, '39 recorded samples, t = 0.400-8.000 s')):
        code, out, _ = run(['compare', '--reference', str(reference)], capsys)
        first = next(line for line in out.splitlines() if line.startswith('Cross-verification'))
        assert code == 0 and first.endswith(f'(Section 2.3, Table 3): {header}'), first
        code, out, _ = run(['compare', '--reference', str(reference), '--json'], capsys)
        assert code == 0 and list(json.loads(out))[:2] == ['samples', 'velocity_offset']
        assert json.loads(out)['samples'] == int(header.split()[0])


def test_bag_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An empty recording directory and a corrupt .mcap: one-line errors, exit 2."""
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'broken.mcap').write_bytes(b'not an mcap file')
    for target, message in ((tmp_path / 'empty', 'no .mcap file'),
                            (tmp_path / 'broken.mcap', 'not an MCAP file')):
        code, _, err = run(['compare', '--reference', str(target)], capsys)
        assert code == 2 and len(err.splitlines()) == 1 and message in err
