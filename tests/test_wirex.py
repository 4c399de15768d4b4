"""WireX ``.wcrfx`` import: every shared design imports or is refused naming the unsupported feature.

The designs are read from ``../shared/robots/wirex`` (``$RCDPR_WIREX_DIR`` overrides), never copied.
"""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from rcdpr_ros.core import se3
from rcdpr_ros.core import spatial_statics as ss
from rcdpr_ros.core.errors import ConfigError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.spatial import spatial_robot_from_dict
from rcdpr_ros.core.wirex import load_wcrfx, wcrfx_to_dict, wcrfx_to_yaml, wirex_search_dir

WIREX = wirex_search_dir()
FILES = sorted(WIREX.glob('*.wcrfx'))
#: Designs the importer refuses, and the feature its message must name.
REFUSED = {
    '2DIPAnema2.wcrfx': 'every exit point and attachment lies in one plane',
    'HRPCables.wcrfx': "winch type 'IPAnema-Winde' is not defined in the file (defined: ['Tecnalia-Winch'])",
}


def test_the_sixteen_designs_are_there():
    assert len(FILES) == 16, f'expected the 16 WireX designs in {WIREX}'


@pytest.mark.parametrize('path', FILES, ids=[p.name for p in FILES])
def test_every_design_imports_or_is_refused_by_name(path):
    if path.name in REFUSED:
        with pytest.raises(ConfigError) as exc:
            load_robot(path)
        assert REFUSED[path.name] in str(exc.value) and path.name in str(exc.value)
        return
    robot = load_robot(path)
    raw = wcrfx_to_dict(path)
    assert robot.n_cables == len(raw['chains']) >= 7
    assert np.all(robot.tension_max > robot.tension_min) and np.all(robot.tension_min >= 0)
    assert robot.platform.mass > 0
    # The YAML that `rcdpr convert` writes loads to the same robot.
    again = spatial_robot_from_dict(yaml.safe_load(wcrfx_to_yaml(path)), 'converted')
    np.testing.assert_allclose(again.rail_origins, robot.rail_origins)
    np.testing.assert_allclose(again.attachments, robot.attachments)
    np.testing.assert_allclose(again.pulley_radius, robot.pulley_radius)
    np.testing.assert_allclose(again.pulley_axis, robot.pulley_axis)
    np.testing.assert_allclose(again.tension_max, robot.tension_max)
    # The pulley model evaluates at a pose below the exit points' centre.
    pose = robot.home_pose() - np.array([0, 0, 0.25 * robot.frame_size[2] + 0.1, 0, 0, 0])
    assert np.all(np.isfinite(se3.cable_lengths(robot, pose)))


def test_ipanema_import_matches_the_bundled_robot():
    imported = load_wcrfx(WIREX / 'IPAnema.wcrfx')
    bundled = load_robot('ipanema_8')
    np.testing.assert_allclose(imported.rail_origins, bundled.rail_origins)
    np.testing.assert_allclose(imported.attachments, bundled.attachments)
    np.testing.assert_allclose(imported.frame_size, bundled.frame_size)
    np.testing.assert_allclose(imported.frame_center, bundled.frame_center)
    assert np.all(imported.tension_max == 720.0) and np.all(imported.tension_min == 0.0)
    np.testing.assert_allclose(imported.pulley_radius, 0.1)
    np.testing.assert_allclose(imported.platform.center_of_gravity, [0.0, 1.0, 0.2])
    np.testing.assert_allclose(np.diag(imported.platform.inertia), 14.0)  # only Ixx is given
    assert imported.platform.mass == 25.0
    # The 0.1 m pulleys lengthen every cable compared with point exit points.
    assert np.all(se3.cable_lengths(imported, bundled.home_pose()) > se3.cable_lengths(bundled, bundled.home_pose()))
    assert bool(ss.spatial_wrench_closure(imported, bundled.home_pose()))


def test_application_limits_stand_in_for_an_undefined_winch():
    robot = load_wcrfx(WIREX / 'Segesta.wcrfx')
    assert np.all(robot.tension_min == 40.0) and np.all(robot.tension_max == 1000.0)


def _write(tmp_path, body, name='x.wcrfx'):
    path = tmp_path / name
    path.write_text(body)
    return path


_CHAIN = ('<chain id="{i}" winchtype="W"><base x="{x}" y="{y}" z="{z}" radius="0"/>'
          '<platform x="{bx}" y="{by}" z="0"/></chain>')


def _design(pattern='3R3T', extra_platform='', winch='<winch name="W"><cable f_max="100"/></winch>'):
    chains = []
    for i, (x, y, z) in enumerate([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0),
                                   (-1, -1, 2), (1, -1, 2), (1, 1, 2), (-1, 1, 2)]):
        chains.append(_CHAIN.format(i=i + 1, x=x, y=y, z=z, bx=0.1 * x, by=0.1 * y).replace(
            '<platform', f'<platform {extra_platform}' if i == 0 else '<platform'))
    return (f'<models><robot name="t" motionpattern="{pattern}"><geometry>{"".join(chains)}</geometry>'
            f'<platform mass="2"/></robot>{winch}</models>')


def test_synthetic_designs_are_refused_with_the_reason(tmp_path):
    assert load_wcrfx(_write(tmp_path, _design())).n_cables == 8
    cases = [
        (_design(pattern='2T'), "motion pattern '2T' is not supported"),
        (_design(extra_platform='a11="0" a21="1" a31="0" a12="-1" a22="0" a32="0" a13="0" a23="0" a33="1"'),
         'non-identity attachment frame'),
        (_design(winch='<winch name="W"><cable f_max="0"/></winch>'), 'f_max 0.0 <= 0'),
        (_design(winch=''), "winch type 'W' is not defined"),
        ('<models><robot', 'not valid XML'),
        ('<models/>', 'no <robot> element'),
    ]
    for body, reason in cases:
        with pytest.raises(ConfigError, match=reason.replace('(', r'\(').replace(')', r'\)')):
            load_wcrfx(_write(tmp_path, body))
    with pytest.raises(ConfigError, match='does not exist'):
        load_robot(tmp_path / 'missing.wcrfx')


def test_wirex_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv('RCDPR_WIREX_DIR', str(tmp_path))
    assert wirex_search_dir() == tmp_path
