"""Declarative parameter specs (rcdpr_ros.ros.parameters): validation without DDS, then on a real node."""
import dataclasses
import math

import pytest
from rcl_interfaces.msg import ParameterType

from rcdpr_ros.core.errors import ConfigError
from rcdpr_ros.ros.parameters import ParameterSnapshot, ParameterSpec, ParameterTable, declare_parameters, one_of

SPECS = [
    ParameterSpec('rate_hz', 1000.0, 'Physics rate (Hz).', range=(10.0, 10000.0), read_only=True),
    ParameterSpec('publish_rate_hz', 100.0, 'Publish rate (Hz).', range=(1.0, 1000.0)),
    ParameterSpec('depth', 5, 'Queue depth.', range=(1, 100)),
    ParameterSpec('mode', 'fast', 'Mode.', validator=one_of('fast', 'exact')),
    ParameterSpec('enabled', True, 'Enabled.'),
    ParameterSpec('initial_pose', [0.0, 0.0, 0.0], 'Pose (m, m, rad).',
                  validator=lambda v: None if len(v) == 3 else f'expected 3 values, got {len(v)}'),
    ParameterSpec('status', ['active', 'locked'], 'Statuses.', validator=one_of('active', 'passive', 'locked')),
    ParameterSpec('initial_sliders', [], 'Slider positions (m); empty: home.', type='double_array',
                  range=(-5.0, 5.0)),
]


def publish_not_faster(snap):
    if snap.publish_rate_hz > snap.rate_hz:
        return f'publish_rate_hz {snap.publish_rate_hz} > rate_hz {snap.rate_hz}'
    return None


TABLE = ParameterTable(SPECS, cross_check=publish_not_faster)


# ----- pure validation ---------------------------------------------------------------------------------

def test_defaults_are_typed():
    d = TABLE.defaults()
    assert d.rate_hz == 1000.0 and d.depth == 5 and d.mode == 'fast' and d.enabled is True
    assert d.initial_pose == (0.0, 0.0, 0.0) and d.initial_sliders == ()
    assert d['status'] == ('active', 'locked')
    with pytest.raises(AttributeError):
        d.rate_hz = 3.0


@pytest.mark.parametrize('updates, reason', [
    ({'rate_hz': 5.0}, "parameter 'rate_hz' = 5.0 rejected: must be in [10, 10000]"),
    ({'depth': 0}, "parameter 'depth' = 0 rejected: must be in [1, 100]"),
    ({'depth': True}, "parameter 'depth' = True rejected: expected integer, got bool True"),
    ({'mode': 'slow'}, "parameter 'mode' = 'slow' rejected: 'slow' is not one of ['fast', 'exact']"),
    ({'publish_rate_hz': math.nan}, "parameter 'publish_rate_hz' = nan rejected: must be finite, got nan"),
    ({'initial_pose': [1.0, 2.0]}, "parameter 'initial_pose' = [1.0, 2.0] rejected: expected 3 values, got 2"),
    ({'status': ['active', 'broken']}, "'broken' is not one of"),
    ({'initial_sliders': [0.0, 6.0]}, 'must be in [-5, 5], got element 6'),
    ({'rate_hz': 50.0, 'publish_rate_hz': 60.0}, 'publish_rate_hz 60.0 > rate_hz 50.0'),
])
def test_invalid_updates_are_rejected_with_the_name_and_value(updates, reason):
    got = TABLE.check(updates)
    assert got is not None and reason in got


def test_valid_updates_pass_and_integers_are_accepted_for_doubles():
    assert TABLE.check({'publish_rate_hz': 50, 'initial_pose': [1, 2, 3], 'unknown.param': 'x'}) is None
    snap = TABLE.snapshot({'publish_rate_hz': 50})
    assert snap.publish_rate_hz == 50.0 and isinstance(snap.publish_rate_hz, float)


def test_read_only_check_on_request():
    assert 'read-only' in TABLE.check({'rate_hz': 500.0}, check_read_only=True)


def test_descriptors_carry_ranges_and_descriptions():
    specs = {s.name: s for s in SPECS}
    d = specs['rate_hz'].descriptor()
    assert d.type == ParameterType.PARAMETER_DOUBLE and d.read_only and d.description == 'Physics rate (Hz).'
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (10.0, 10000.0)
    i = specs['depth'].descriptor()
    assert (i.integer_range[0].from_value, i.integer_range[0].to_value, i.integer_range[0].step) == (1, 100, 1)
    a = specs['initial_sliders'].descriptor()
    assert a.type == ParameterType.PARAMETER_DOUBLE_ARRAY and 'each element in [-5, 5]' in a.additional_constraints


def test_bad_specs_are_refused():
    with pytest.raises(ConfigError, match='default rejected'):
        ParameterSpec('x', 0.0, 'x', range=(1.0, 2.0))
    with pytest.raises(ConfigError, match='cannot infer'):
        ParameterSpec('x', [], 'x')
    with pytest.raises(ConfigError, match='declared twice'):
        ParameterTable([SPECS[0], SPECS[0]])


def test_snapshot_maps_dotted_names():
    snap = ParameterSnapshot({'qp.max_iter': 10})
    assert snap.qp_max_iter == 10 and dict(snap) == {'qp.max_iter': 10}


# ----- on an rclpy node (one participant, loopback only; no other process involved) ---------------------

@dataclasses.dataclass
class Typed:
    rate_hz: float
    publish_rate_hz: float
    depth: int
    mode: str
    enabled: bool
    initial_pose: tuple
    status: tuple
    initial_sliders: tuple


@pytest.mark.ros
def test_declared_parameters_on_a_node(ros_context):
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    node = Node('param_test', context=ros_context,
                parameter_overrides=[Parameter('rate_hz', Parameter.Type.INTEGER, 500),
                                     Parameter('mode', Parameter.Type.STRING, 'exact')])
    try:
        params = declare_parameters(node, TABLE)
        assert params.snapshot.rate_hz == 500.0  # the integer override was taken for a double
        assert params.snapshot.mode == 'exact' and params.snapshot.initial_sliders == ()
        assert node.describe_parameter('rate_hz').read_only
        seen = []
        params.add_listener(lambda snap, changes: seen.append(dict(changes)))

        ok = node.set_parameters([Parameter('publish_rate_hz', Parameter.Type.DOUBLE, 20.0)])[0]
        assert ok.successful and params.snapshot.publish_rate_hz == 20.0
        assert seen == [{'publish_rate_hz': 20.0}]

        bad = node.set_parameters([Parameter('mode', Parameter.Type.STRING, 'slow')])[0]
        assert not bad.successful and "parameter 'mode' = 'slow' rejected" in bad.reason
        assert node.get_parameter('mode').value == 'exact' and params.snapshot.mode == 'exact'

        cross = node.set_parameters([Parameter('publish_rate_hz', Parameter.Type.DOUBLE, 800.0)])[0]
        assert not cross.successful and 'publish_rate_hz 800.0 > rate_hz 500.0' in cross.reason

        ro = node.set_parameters([Parameter('rate_hz', Parameter.Type.DOUBLE, 600.0)])[0]
        assert not ro.successful and 'read-only' in ro.reason

        empty = node.set_parameters([Parameter('initial_sliders', Parameter.Type.DOUBLE_ARRAY, [0.1, 0.2])])[0]
        assert empty.successful and params.snapshot.initial_sliders == (0.1, 0.2)
        typed = params.as_type(Typed)
        assert typed.depth == 5 and typed.initial_sliders == (0.1, 0.2)
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_invalid_start_up_override_raises_naming_the_parameter(ros_context):
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    node = Node('param_test_bad', context=ros_context,
                parameter_overrides=[Parameter('depth', Parameter.Type.INTEGER, 1000)])
    try:
        with pytest.raises(InvalidParameterValueException, match='depth'):
            declare_parameters(node, TABLE)
    finally:
        node.destroy_node()


def test_size_is_checked_first_and_reasons_never_repeat_a_big_value():
    import array
    spec = ParameterSpec('scale', [1.0, 1.0, 1.0], 'Scale.', range=(0.0, 10.0))
    big = array.array('d', [math.nan] * 1_000_000)
    reason = ParameterTable([spec]).check({'scale': big})
    assert reason == "parameter 'scale' = <1000000 elements> rejected: 1000000 elements, more than the 256 allowed"
    long_path = ParameterSpec('robot', 'lab_4prpr', 'Robot.')
    assert 'more than the 4096 allowed' in long_path.check('x' * 5000)
    reason = ParameterTable([spec]).check({'scale': [1.0] * 20 + [11.0]})
    assert reason.startswith("parameter 'scale' = <21 elements> rejected: must be in [0, 10]"), reason
    assert len(ParameterTable([long_path]).check({'robot': 'y' * 5000})) < 200


def test_weakening_changes_are_told_apart_from_safe_ones():
    from rcdpr_ros.ros.parameters import larger_weakens, zero_or_larger_weakens
    assert larger_weakens(0.2, 0.5) and not larger_weakens(0.2, 0.1)
    assert zero_or_larger_weakens(5.0, 0.0) and zero_or_larger_weakens(5.0, 6.0)
    assert not zero_or_larger_weakens(0.0, 5.0) and not zero_or_larger_weakens(5.0, 4.0)


def test_command_line_parameters_are_read_from_the_ros_args_only():
    from rcdpr_ros.ros.node_main import command_line_parameters
    args = ['prog', '-p', 'ignored:=1', '--ros-args', '--params-file', 'a.yaml', '-p', 'rate_hz:=500',
            '--param', 'slider_status:=[locked, active]', '-p', 'model_node:frame_id:=map', '-p', 'name:=\'1\'',
            '-r', 'a:=b', '--', '-p', 'after:=2']
    got = {p.name: p.value for p in command_line_parameters(args)}
    assert got == {'rate_hz': 500, 'slider_status': ['locked', 'active'], 'name': '1'}
