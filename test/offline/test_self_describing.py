"""Self-describing recordings and recordings of several gears (part 4).

Recordings are written by the package's Recorder with the custom_data and the geometry
attachment the node writes (gear_kinematics.bag.provenance), and read back by independent
readers: rosbags (metadata.yaml's custom_data) and the mcap reader (the ``rosbag2`` metadata
record and the attachment). ``analyze`` must then evaluate the model with the attached
geometry unless ``--config`` says otherwise, and refuse to mix two gears.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

from mcap.reader import make_reader
import pytest
from rosbags.rosbag2 import Reader
import yaml

import gear_kinematics as gk
from gear_kinematics.bag import provenance
from gear_kinematics.bag.writer import Recorder, TopicSpec
from gear_kinematics.model.config import default_config_path
from gear_kinematics.model.topology import JOINT_NAMES
from gear_kinematics.wire import msgdefs
from gear_kinematics.wire.encode import float64_cdr, JointStateTemplate
from gear_kinematics.wire.si import M_PER_MM, state_si

REPO = Path(__file__).resolve().parents[2]
TABLE2_BYTES = default_config_path().read_bytes()


def modified_geometry_bytes() -> bytes:
    """Table 2 with another guiding dyad (the corrective pair of Eq. 38, Section 3.4)."""
    data = yaml.safe_load(TABLE2_BYTES)
    data['links_mm']['GH'], data['links_mm']['HI'] = 197.16, 192.15
    return yaml.safe_dump(data, sort_keys=False).encode()


def record(directory: Path, geometry_bytes: bytes, namespaces: tuple[str, ...] = ('',),
           parameters: dict | None = None, samples: int = 40) -> Path:
    """A recording as the node makes it: lengths in, joint_states out, per namespace."""
    geometry = gk.model.config.geometry_from_mapping(yaml.safe_load(geometry_bytes))
    specs = []
    for ns in namespaces:
        specs += [TopicSpec(f'{ns}/actuator/length', msgdefs.FLOAT64),
                  TopicSpec(f'{ns}/joint_states', msgdefs.JOINT_STATE)]
    template = JointStateTemplate(JOINT_NAMES, 'gear_base')
    start_ns = 1_700_000_000 * 10**9
    with Recorder(directory, topics=specs,
                  custom_data=provenance.custom_data(geometry_bytes, parameters or {}),
                  attachments=[provenance.geometry_attachment(geometry_bytes, start_ns)]
                  ) as recorder:
        for k in range(samples):
            t_ns = start_ns + k * 10_000_000
            s_mm = geometry.s0_mm + (geometry.s_end_mm - geometry.s0_mm) * k / samples
            state = state_si(gk.model.kinematics.solve_scalar(geometry, s_mm,
                                                             geometry.rate_mm_s, 0.0))
            for ns in namespaces:
                recorder.write(f'{ns}/actuator/length', float64_cdr(s_mm * M_PER_MM), t_ns)
                recorder.write(f'{ns}/joint_states', template.encode(
                    t_ns, state.joint_position, state.joint_velocity), t_ns + 1)
    return directory


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', *args],
                          capture_output=True, text=True, cwd=REPO, timeout=300)


def test_custom_data_and_attachment_read_back_by_rosbags_and_mcap(tmp_path):
    """custom_data in metadata.yaml (rosbags) and the MCAP (mcap), and the attachment.

    The three keys, in metadata.yaml and in the MCAP's rosbag2 metadata record alike; the
    sha256 is that of the geometry file's bytes, the attachment those bytes.
    """
    geometry = modified_geometry_bytes()
    bag = record(tmp_path / 'run', geometry, parameters={'mode': 'subscribe', 'rate_hz': 100.0})
    with Reader(bag) as reader:
        custom = reader.storage.metadata.custom  # rosbags' custom_data of metadata.yaml
    assert custom['gear_kinematics.version'] == '0.1.0'  # setup.py
    assert custom['gear_kinematics.geometry_sha256'] == provenance.sha256_hex(geometry)
    assert len(custom['gear_kinematics.geometry_sha256']) == 64
    assert json.loads(custom['gear_kinematics.parameters']) == {'mode': 'subscribe',
                                                                'rate_hz': 100.0}
    with open(next(bag.glob('*.mcap')), 'rb') as stream:
        reader = make_reader(stream)
        records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        attachments = list(reader.iter_attachments())
    assert records, 'no rosbag2 metadata record'
    info = yaml.safe_load(records[-1].metadata['serialized_metadata'])
    assert info['custom_data'] == custom  # rosbag2's BagMetadata, as in metadata.yaml
    assert [(a.name, a.media_type) for a in attachments] == [('landing_gear.yaml',
                                                              'application/yaml')]
    assert attachments[0].data == geometry
    read = provenance.read_provenance(bag)
    assert read.geometry_yaml == geometry and read.geometry_sha256 == provenance.sha256_hex(
        geometry)
    assert read.parameters == {'mode': 'subscribe', 'rate_hz': 100.0}


def test_analyze_uses_the_attached_geometry_without_config(tmp_path):
    """A recording made with another geometry is analysed with its own by default.

    Made with the Eq. 38 corrective dyad: analyze matches it to rounding without --config,
    and with --config (Table 2) the same outputs deviate; the report names the geometry.
    """
    bag = record(tmp_path / 'run', modified_geometry_bytes())
    own = cli('analyze', str(bag), '--json')
    assert own.returncode == 0, own.stderr
    report = json.loads(own.stdout)
    assert report['geometry'].startswith('run_0.mcap:landing_gear.yaml attached to')
    errors = report['max_deviation']['joint_states']
    assert max(d['max_abs_error_rad'] for k, d in errors.items() if k != 'actuator_ab'
               ) < 1e-9
    other = cli('analyze', str(bag), '--json', '--config', str(default_config_path()))
    assert other.returncode == 0, other.stderr
    report = json.loads(other.stdout)
    assert report['geometry'] == f'--config {default_config_path()}'
    # joint_h, the interior angle at H, differs when GH and HI differ
    assert report['max_deviation']['joint_states']['joint_h']['max_abs_error_rad'] > 1e-3
    text = cli('analyze', str(bag))
    assert 'geometry: run_0.mcap:landing_gear.yaml attached to' in text.stdout


def test_a_recording_without_attachment_uses_the_packaged_geometry(tmp_path):
    directory = tmp_path / 'plain'
    with Recorder(directory, topics=[TopicSpec('/actuator/length', msgdefs.FLOAT64)]) as rec:
        rec.write('/actuator/length', float64_cdr(0.45), 1)
    out = cli('analyze', str(directory))
    assert out.returncode == 0, out.stderr
    assert 'geometry: the packaged landing_gear.yaml (no geometry attached to' in out.stdout


def test_two_gears_ask_for_a_namespace_and_analyse_apart(tmp_path):
    """A recording of /left_gear and /right_gear: analyze names both and exits 2.

    With --namespace each is analysed alone (its own sample count).
    """
    bag = record(tmp_path / 'two', TABLE2_BYTES, namespaces=('/left_gear', '/right_gear'))
    mixed = cli('analyze', str(bag))
    assert mixed.returncode == 2 and mixed.stdout == ''
    assert mixed.stderr.strip().endswith(
        'the recording holds 2 gears, in the namespaces /left_gear, /right_gear: choose one '
        'with --namespace')
    assert len(mixed.stderr.strip().splitlines()) == 1
    for ns in ('/left_gear', 'right_gear'):
        one = cli('analyze', str(bag), '--namespace', ns, '--json')
        assert one.returncode == 0, one.stderr
        report = json.loads(one.stdout)
        assert report['namespace'] == '/' + ns.strip('/')
        assert report['samples'] == 40 and report['length_topic'] == 'actuator/length'
    wrong = cli('analyze', str(bag), '--namespace', '/nose_gear')
    assert wrong.returncode == 2
    assert 'no gear in the namespace /nose_gear (the recording has /left_gear, /right_gear)' \
        in wrong.stderr
    compare = cli('compare', '--reference', str(bag))
    assert compare.returncode == 2 and '--namespace' in compare.stderr


def test_one_namespaced_gear_needs_no_namespace(tmp_path):
    bag = record(tmp_path / 'left', TABLE2_BYTES, namespaces=('/left_gear',))
    out = cli('analyze', str(bag), '--json')
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)['namespace'] == '/left_gear'


@pytest.mark.parametrize('topic, expected', [
    ('/joint_states', ('', 'joint_states')),
    ('/left_gear/joint_states', ('/left_gear', 'joint_states')),
    ('/a/b/mechanism/joints', ('/a/b', 'mechanism/joints')),
    ('/left_gear/actuator/length', ('/left_gear', 'actuator/length')),
    ('/diagnostics', ('', 'diagnostics')),
    ('/left_gear/diagnostics', None),
    ('/my_joint_states', None),
])
def test_split_topic(topic, expected):
    from gear_kinematics.offline.recording import split_topic
    assert split_topic(topic) == expected
