"""The loopback DDS set-up itself: discovery works with the profile, and nothing listens off 127.0.0.1."""
import sys

import pytest
from std_msgs.msg import String

import ros_harness
from rcdpr_ros import launcher
from rcdpr_ros.ros import qos

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

TALKER = '''
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('smoke_talker')
pub = node.create_publisher(String, 'smoke', 10)
print('talking', flush=True)
try:
    while rclpy.ok():
        pub.publish(String(data='hello from ' + sys.argv[1]))
        rclpy.spin_once(node, timeout_sec=0.05)
except KeyboardInterrupt:
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
'''


def udp_sockets():
    """(address hex, port) of every UDP socket bound in this network namespace."""
    out = []
    for path in ('/proc/net/udp', '/proc/net/udp6'):
        with open(path) as f:
            for line in f.readlines()[1:]:
                local = line.split()[1]
                addr, port = local.split(':')
                out.append((addr, int(port, 16)))
    return out


def test_pub_sub_discovery_over_the_loopback_profile(ros_env):
    talkers = [ros_env.group.start(f'talker{k}', [sys.executable, '-c', TALKER, str(k)], ros_env.env)
               for k in range(2)]
    probe = ros_env.probe()
    inbox = probe.subscribe('smoke', String, qos.commands())
    assert probe.wait_for(lambda: {m.data for m in inbox.messages()} >= {'hello from 0', 'hello from 1'}, 15.0), \
        [t.output() for t in talkers]
    # Every DDS port of this domain (7400 + 250 d ... + 249) is bound to 127.0.0.1 only.
    d = ros_env.domain_id
    dds = [(a, p) for a, p in udp_sockets() if 7400 + 250 * d <= p < 7400 + 250 * (d + 1)]
    assert len(dds) >= 6, dds  # 2 ports (discovery, user data) per participant: 2 talkers + probe
    assert all(a == '0100007F' for a, _ in dds), dds
    for t in talkers:
        assert ros_env.stop(t) == 0, t.output()


def test_session_network_isolation():
    iso = ros_harness.prepare_session()
    import os
    assert os.environ['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_localhost.xml')
    with open('/proc/self/net/dev') as f:
        interfaces = {line.split(':')[0].strip() for line in f.readlines()[2:]}
    if iso['mode'] == 'netns':
        assert interfaces == {'lo'}  # nothing but loopback exists for this session and its children
    else:
        assert iso['mode'] == 'loopback' and iso['reason']
    assert launcher.loopback_works()


def test_domain_ids_differ_between_scenarios():
    ids = [ros_harness.next_domain_id() for _ in range(5)]
    assert len(set(ids)) == 5 and all(1 <= i <= 101 for i in ids)
