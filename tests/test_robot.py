"""Robot descriptions: the bundled robots load, and every invalid field is reported by name."""
import copy
import re

import numpy as np
import pytest
import yaml

from rcdpr_ros.core.errors import ConfigError
from rcdpr_ros.core.robot import load_robot, resolve_robot_path, robot_from_dict

BUNDLED = ('paper_4rpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'lab_4prpr')


def raw(name='paper_4prpr'):
    """The parsed YAML of a bundled robot (a fresh copy to mutate)."""
    return yaml.safe_load(resolve_robot_path(name).read_text())


def rpr_chain(k, anchor, attachment):
    return {'name': f'chain{k}', 'joints': [
        {'name': f'pivot{k}', 'type': 'R', 'status': 'passive', 'anchor': anchor},
        {'name': f'cable{k}', 'type': 'P', 'status': 'active', 'tension': [0.0, 2.0], 'length': [0.01, 2.0]},
        {'name': f'contact{k}', 'type': 'R', 'status': 'passive', 'attachment': attachment}]}


def expect_error(data, field, *, message=None):
    """``robot_from_dict`` raises ConfigError whose message starts with ``field`` (and contains ``message``)."""
    with pytest.raises(ConfigError) as info:
        robot_from_dict(data, source='robot')
    text = str(info.value)
    assert text.startswith(field), text
    if message is not None:
        assert message in text, text
    return text


# ----- bundled robots ---------------------------------------------------------------------------------

@pytest.mark.parametrize('name', BUNDLED)
def test_bundled_robots_load_with_consistent_arrays(name):
    robot = load_robot(name)
    n, k = robot.n_cables, robot.n_sliders
    assert (n, k) == (4, 4)
    assert robot.name == name
    assert robot.attachments.shape == (2, n) and robot.rail_origins.shape == (2, n)
    assert np.allclose(np.hypot(*robot.rail_directions), 1.0)
    assert np.all(robot.tension_min <= robot.tension_max)
    assert np.all(robot.slider_travel_min <= robot.slider_home)
    assert np.all(robot.slider_home <= robot.slider_travel_max)
    assert robot.joint_names == robot.slider_names + robot.cable_names
    assert robot.actuator_names == robot.cable_names + tuple(robot.slider_names[j] for j in robot.active_sliders)
    # Exit point of slider j = rail origin + s_j * rail direction: on the frame edge, and for the paper
    # robots at home exactly on the frame corners.
    a = robot.rail_origins + robot.slider_home * robot.rail_directions
    half = robot.frame_half
    assert np.allclose(np.abs(a[1]), half[1]) and np.all(np.abs(a[0]) <= half[0])
    if name.startswith('paper'):
        assert np.allclose(np.abs(a), half[:, None])
    with pytest.raises(ValueError):
        robot.tension_max[0] = 5.0  # derived arrays are read-only


def test_bundled_statuses_match_the_paper_cases():
    assert load_robot('paper_4rpr').slider_status == ('locked',) * 4
    assert load_robot('paper_4prpr').slider_status == ('active',) * 4
    case4 = load_robot('paper_3rpr_1prpr')
    assert case4.slider_status == ('active', 'locked', 'locked', 'locked')
    assert case4.actuator_names == ('cable1', 'cable2', 'cable3', 'cable4', 'slider1')
    paper = load_robot('paper_4prpr')
    assert paper.frame_size == (1.0, 1.0)
    assert (paper.platform.width, paper.platform.height) == (0.39, 0.16)
    assert np.allclose(paper.tension_min, 0.0) and np.allclose(paper.tension_max, 1.0)
    assert np.allclose(paper.slider_force_min, -0.1) and np.allclose(paper.slider_force_max, 0.1)


def test_load_by_path_and_unknown_names(tmp_path):
    path = tmp_path / 'mine.yaml'
    data = raw()
    data['name'] = 'mine'
    path.write_text(yaml.safe_dump(data))
    assert load_robot(str(path)).name == 'mine'
    with pytest.raises(ConfigError, match=r"robot: 'no_such_robot' is neither a file nor a known robot.*paper_4rpr"):
        load_robot('no_such_robot')
    with pytest.raises(ConfigError, match='does not exist'):
        load_robot(str(tmp_path / 'missing' / 'x.yaml'))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: [unclosed\n')
    with pytest.raises(ConfigError, match='bad.yaml: not valid YAML'):
        load_robot(str(bad))


def test_rpr_chains_have_fixed_anchors_and_no_slider():
    data = raw()
    data['chains'][1] = rpr_chain(2, [-0.5, 0.5], [-0.195, 0.08])
    robot = robot_from_dict(data)
    assert robot.n_cables == 4 and robot.n_sliders == 3
    assert robot.slider_chains == (0, 2, 3)
    assert np.allclose(robot.rail_origins[:, 1], [-0.5, 0.5])
    assert np.allclose(robot.rail_directions[:, 1], 0.0)
    assert robot.cable_names[1] == 'cable2'


def test_rail_direction_is_normalised():
    data = raw()
    data['chains'][0]['joints'][0]['rail']['direction'] = [3.0, 0.0]
    robot = robot_from_dict(data)
    assert np.allclose(robot.rail_directions[:, 0], [1.0, 0.0])


# ----- errors name the field ------------------------------------------------------------------------

def test_missing_fields_are_named():
    for path, field in [((), 'name'), ((), 'platform'), ((), 'chains'), (('platform',), 'width'),
                        (('frame',), 'height')]:
        data = raw()
        node = data
        for key in path:
            node = node[key]
        del node[field]
        expect_error(data, 'robot' + ''.join(f'.{p}' for p in path) + f'.{field}', message='missing required field')
    data = raw()
    del data['chains'][2]['joints'][2]['tension']
    expect_error(data, 'robot.chains[2].joints[2].tension', message='missing required field')
    data = raw()
    del data['chains'][0]['joints'][0]['rail']['travel']
    expect_error(data, 'robot.chains[0].joints[0].rail.travel', message='missing')
    data = raw()
    del data['chains'][3]['joints'][3]['attachment']
    expect_error(data, 'robot.chains[3].joints[3].attachment', message='missing')


def test_wrong_types_are_named():
    cases = [
        (lambda d: d['platform'].__setitem__('width', 'wide'), 'robot.platform.width', 'expected a number'),
        (lambda d: d['platform'].__setitem__('mass', True), 'robot.platform.mass', 'expected a number'),
        (lambda d: d.__setitem__('frame', [1.0, 1.0]), 'robot.frame', 'expected a mapping'),
        (lambda d: d.__setitem__('chains', {'a': 1}), 'robot.chains', 'non-empty list'),
        (lambda d: d.__setitem__('chains', []), 'robot.chains', 'non-empty list'),
        (lambda d: d['chains'][0].__setitem__('joints', 'PRPR'), 'robot.chains[0].joints', 'list of joints'),
        (lambda d: d['chains'][1]['joints'][2].__setitem__('tension', 1.0), 'robot.chains[1].joints[2].tension',
         'list of 2 numbers'),
        (lambda d: d['chains'][1]['joints'][3].__setitem__('attachment', [0.1, 'x']),
         'robot.chains[1].joints[3].attachment[1]', 'expected a number'),
        (lambda d: d['chains'][0]['joints'][0]['rail'].__setitem__('origin', [0.0, 0.5, 0.0]),
         'robot.chains[0].joints[0].rail.origin', 'list of 2 numbers'),
        (lambda d: d.__setitem__('gravity', [0.0, float('nan')]), 'robot.gravity[1]', 'finite'),
        (lambda d: d['chains'][2]['joints'][0].__setitem__('name', None), 'robot.chains[2].joints[0].name',
         'non-empty string'),
        (lambda d: d.__setitem__('name', 3), 'robot.name', 'non-empty string'),
        (lambda d: d['chains'][0]['joints'][0].__setitem__('mass', -1.0), 'robot.chains[0].joints[0].mass', '> 0'),
        (lambda d: d['platform'].__setitem__('height', 0.0), 'robot.platform.height', '> 0'),
    ]
    for mutate, field, message in cases:
        data = raw()
        mutate(data)
        expect_error(data, field, message=message)
    with pytest.raises(ConfigError, match='expected a mapping at top level'):
        robot_from_dict([1, 2, 3])


def test_min_greater_than_max_limits_are_named():
    for j, key in ((2, 'tension'), (2, 'length'), (0, 'force')):
        data = raw()
        data['chains'][1]['joints'][j][key] = [1.0, 0.5]
        expect_error(data, f'robot.chains[1].joints[{j}].{key}', message='min 1.0 > max 0.5')
    data = raw()
    data['chains'][0]['joints'][0]['rail']['travel'] = [0.5, -0.5]
    expect_error(data, 'robot.chains[0].joints[0].rail.travel', message='min 0.5 > max -0.5')
    data = raw()
    data['chains'][0]['joints'][2]['tension'] = [-1.0, 1.0]
    expect_error(data, 'robot.chains[0].joints[2].tension', message='min must be >= 0')
    data = raw()
    data['chains'][0]['joints'][0]['rail']['home'] = 0.7
    expect_error(data, 'robot.chains[0].joints[0].rail.home', message='outside travel')


def test_degenerate_geometry_is_named():
    # Two sliders homed on the same corner: coincident exit points.
    data = raw()
    data['chains'][1]['joints'][0]['rail']['home'] = 0.5
    expect_error(data, 'robot.chains[0] and chains[1]', message='coincident exit point at home')
    # Two fixed anchors at the same point.
    data = raw()
    data['chains'][0] = rpr_chain(1, [0.5, 0.5], [0.195, 0.08])
    data['chains'][1] = rpr_chain(2, [0.5, 0.5], [-0.195, 0.08])
    expect_error(data, 'robot.chains[0] and chains[1]', message='coincident exit point')
    # Coincident attachments.
    data = raw()
    data['chains'][2]['joints'][3]['attachment'] = [0.195, -0.08]
    expect_error(data, 'robot.chains[2] and chains[3]', message='coincident attachment')
    # Zero-length cable: its admissible lengths are all zero.
    data = raw()
    data['chains'][3]['joints'][2]['length'] = [0.0, 0.0]
    expect_error(data, 'robot.chains[3].joints[2].length', message='zero-length cable')
    # Zero-length cable with the platform at the origin: the exit point is the attachment.
    data = raw()
    data['chains'][0] = rpr_chain(1, [0.195, 0.08], [0.195, 0.08])
    expect_error(data, 'robot.chains[0]', message='zero-length cable')
    # Zero rail direction and a zero-length rail.
    data = raw()
    data['chains'][2]['joints'][0]['rail']['direction'] = [0.0, 0.0]
    expect_error(data, 'robot.chains[2].joints[0].rail.direction', message='zero vector')
    data = raw()
    data['chains'][2]['joints'][0]['rail']['travel'] = [-0.5, -0.5]
    data['chains'][2]['joints'][0]['rail']['home'] = -0.5
    expect_error(data, 'robot.chains[2].joints[0].rail.travel', message='degenerate rail')
    # Attachment off the platform; duplicate joint names.
    data = raw()
    data['chains'][0]['joints'][3]['attachment'] = [0.3, 0.08]
    expect_error(data, 'robot.chains[0]', message='outside the 0.39 x 0.16 m platform')
    data = raw()
    data['chains'][1]['joints'][2]['name'] = 'cable1'
    expect_error(data, 'robot.chains', message="duplicate names ['cable1']")


def test_unknown_status_and_joint_type_order_are_named():
    data = raw()
    data['chains'][1]['joints'][0]['status'] = 'broken'
    expect_error(data, 'robot.chains[1].joints[0].status', message="'broken' is not one of")
    data = raw()
    data['chains'][1]['joints'][1]['status'] = 'active'  # revolutes are passive
    expect_error(data, 'robot.chains[1].joints[1].status', message="'active' is not one of ('passive',)")
    data = raw()
    data['chains'][1]['joints'][2]['status'] = 'locked'  # cables are active
    expect_error(data, 'robot.chains[1].joints[2].status', message="is not one of ('active',)")
    data = raw()
    data['chains'][0]['joints'][0]['type'] = 'X'
    expect_error(data, 'robot.chains[0].joints[0].type', message="'X' is not P or R")
    data = raw()
    joints = data['chains'][0]['joints']
    data['chains'][0]['joints'] = [joints[1], joints[0], joints[2], joints[3]]  # R P P R
    text = expect_error(data, 'robot.chains[0].joints', message="joint types 'RPPR'")
    assert 'PRPR' in text and 'RPR' in text
    data = raw()
    data['chains'][0]['joints'] = joints[:3]  # P R P: no contact revolute
    expect_error(data, 'robot.chains[0].joints', message="joint types 'PRP'")


# ----- with_slider_status -----------------------------------------------------------------------------

def test_with_slider_status_changes_only_statuses():
    robot = load_robot('paper_4prpr')
    case4 = robot.with_slider_status({'slider2': 'locked', 'slider3': 'locked', 'slider4': 'locked'})
    assert case4.slider_status == load_robot('paper_3rpr_1prpr').slider_status
    assert case4.actuator_names == ('cable1', 'cable2', 'cable3', 'cable4', 'slider1')
    assert robot.slider_status == ('active',) * 4  # the original is untouched
    seq = robot.with_slider_status(['passive', 'active', 'locked', 'active'])
    assert seq.slider_status == ('passive', 'active', 'locked', 'active')
    assert seq.active_sliders == (1, 3)
    assert np.array_equal(seq.attachments, robot.attachments)
    assert np.array_equal(seq.slider_force_max, robot.slider_force_max)


def test_with_slider_status_validation():
    robot = load_robot('paper_4prpr')
    with pytest.raises(ConfigError, match=re.escape("slider_status: unknown slider name(s) ['slider9']")):
        robot.with_slider_status({'slider9': 'locked'})
    with pytest.raises(ConfigError, match='expected 4 entries, got 3'):
        robot.with_slider_status(['locked'] * 3)
    with pytest.raises(ConfigError, match=re.escape("slider_status[slider2]: 'stuck' is not one of")):
        robot.with_slider_status({'slider2': 'stuck'})
    with pytest.raises(ConfigError, match="got the string 'locked'"):
        robot.with_slider_status('locked')


def test_overflowing_numbers_and_unpublishable_names():
    data = raw()
    data['frame']['width'] = 10 ** 400  # YAML reads 400 digits as an int
    expect_error(data, 'robot.frame.width', message='must be finite')
    data = raw()
    data['chains'][0]['joints'][2]['tension'] = [0, 10 ** 400]
    expect_error(data, 'robot.chains[0].joints[2].tension[1]', message='must be finite')
    data = raw()
    data['platform']['width'] = 1e200  # the default inertia overflows to inf
    data['chains'][0]['joints'][3]['attachment'] = [0.195, 0.08]
    expect_error(data, 'robot.platform.inertia', message='must be finite')
    for name in ('cable,1', 'cable:1'):
        data = raw()
        data['chains'][0]['joints'][2]['name'] = name
        expect_error(data, 'robot.chains[0].joints[2].name', message="contains ',' or ':'")


def test_non_path_and_non_sequence_arguments_are_config_errors():
    for value in (None, 3):
        with pytest.raises(ConfigError, match='robot: expected a robot name or a YAML path'):
            load_robot(value)
        with pytest.raises(ConfigError, match='slider_status: expected a mapping'):
            load_robot('paper_4prpr').with_slider_status(value)


def test_robot_from_dict_does_not_mutate_its_input():
    data = raw()
    before = copy.deepcopy(data)
    robot_from_dict(data)
    assert data == before


@pytest.mark.parametrize('path', [(), ('platform',), ('frame',), ('chains', 0), ('chains', 0, 'joints', 0),
                                  ('chains', 0, 'joints', 0, 'rail'), ('chains', 0, 'joints', 2)])
def test_unknown_fields_are_rejected_with_their_location(path):
    """A typo in an optional field (e.g. 'damping' spelled 'dampng') must not silently use the default."""
    raw = copy.deepcopy(yaml.safe_load(resolve_robot_path('lab_4prpr').read_text()))
    node = raw
    for p in path:
        node = node[p]
    node['dampng'] = 1.0
    with pytest.raises(ConfigError, match=r"unknown field\(s\) \['dampng'\]"):
        robot_from_dict(raw, source='lab')
