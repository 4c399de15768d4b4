"""tension_allocator built in-process (no other node): parameter changes keep the loop's state."""
import numpy as np
import pytest
from rclpy.parameter import Parameter

pytestmark = pytest.mark.ros


def test_a_parameter_change_during_a_slider_move_keeps_the_move(ros_context):
    from rcdpr_ros.ros.tension_allocator import TensionAllocatorNode
    node = TensionAllocatorNode(context=ros_context,
                                parameter_overrides=[Parameter('robot', value='lab_4prpr'),
                                                     Parameter('start_type_description_service', value=False)])
    try:
        loop = node.loop
        loop.targets[:] = [0.5, -0.4, -0.3, 0.2]
        loop.target_velocities[:] = [0.1, 0.0, -0.05, 0.0]
        loop.target_times[:] = [3.0, 3.0, 3.5, 0.0]
        loop.reference[:] = [0.45, -0.4, -0.25, 0.2]
        loop.reference_velocity[:] = [0.1, 0.0, -0.05, 0.0]
        loop.last_safe = np.arange(8.0)
        result = node.set_parameters([Parameter('tension_weight', value=2.0)])[0]
        assert result.successful, result.reason
        node._apply_pending()
        assert node.loop is not loop and node.loop.settings.tension_weight == 2.0
        for name in ('targets', 'target_velocities', 'target_times', 'reference', 'reference_velocity'):
            assert np.array_equal(getattr(node.loop, name), getattr(loop, name)), name
        assert np.array_equal(node.loop.last_safe, np.arange(8.0))
        # an invalid update is refused with a reason and changes nothing
        bad = node.set_parameters([Parameter('tension_weight', value=-1.0)])[0]
        assert not bad.successful and 'tension_weight' in bad.reason
        assert node.params.snapshot.tension_weight == 2.0
    finally:
        node.destroy_node()
