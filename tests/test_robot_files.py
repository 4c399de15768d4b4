"""Robot files that must be refused before they cost anything, and CLI output paths checked up front.

Each refusal is a ConfigError (exit 2 on the command line) naming the file and what is wrong: duplicate
keys, YAML aliases and anchors (an alias bomb is refused at its first alias), oversized files, deep
nesting, robots that cannot be fully constrained, robot names that are not safe in file names.
"""
import time

import pytest
import yaml

from rcdpr_ros import cli
from rcdpr_ros.core.errors import ConfigError
from rcdpr_ros.core.robot import (MAX_ROBOT_FILE_BYTES, MAX_ROBOT_NESTING, load_robot, parse_robot_yaml,
                                  resolve_robot_path, robot_from_dict)


def bundled_text(name='paper_4prpr'):
    return resolve_robot_path(name).read_text()


def write(tmp_path, text, name='robot.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_bundled_robot_file_still_loads_and_parses_like_safe_load():
    text = bundled_text()
    assert parse_robot_yaml(text, 'x') == yaml.safe_load(text)
    assert load_robot('paper_4prpr').n_cables == 4


def test_duplicate_keys_are_refused_with_both_lines(tmp_path):
    text = bundled_text().replace('frame: {width: 1.0, height: 1.0}',
                                  'frame: {width: 1.0, height: 1.0}\nframe: {width: 9.0, height: 9.0}')
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=r"robot\.yaml, line \d+: duplicate key 'frame' \(first at line \d+\)"):
        load_robot(str(path))
    # inside a flow mapping too
    with pytest.raises(ConfigError, match="duplicate key 'width'"):
        parse_robot_yaml('frame: {width: 1.0, width: 2.0}\n', 'r.yaml')


@pytest.mark.parametrize('text, what', [
    ('a: &x [1, 2]\nb: *x\n', 'anchor &x'),
    ('base: &b {mass: 1.0}\nplatform:\n  <<: *b\n', 'anchor &b'),
    ('name: *undefined\n', 'alias \\*undefined'),
])
def test_aliases_and_anchors_are_refused(text, what):
    with pytest.raises(ConfigError, match=f'r.yaml, line 1: YAML {what} is not allowed'):
        parse_robot_yaml(text, 'r.yaml')


def test_an_alias_bomb_is_refused_in_milliseconds(tmp_path):
    # "billion laughs": 9 levels of 9 aliases each, 9**9 = 387 million nodes once expanded
    lines = ['l0: &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]']
    lines += [f'l{k}: &l{k} [' + ', '.join([f'*l{k - 1}'] * 9) + ']' for k in range(1, 10)]
    path = write(tmp_path, '\n'.join(lines) + '\n', 'bomb.yaml')
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match='bomb.yaml, line 1: YAML anchor &l0 is not allowed'):
        load_robot(str(path))
    # the bound is the behaviour (refused before any expansion), loose for a loaded machine
    assert time.perf_counter() - t0 < 0.5


def test_oversized_files_are_refused_before_parsing(tmp_path):
    path = write(tmp_path, bundled_text() + '#' * (MAX_ROBOT_FILE_BYTES + 1), 'huge.yaml')
    with pytest.raises(ConfigError, match=f'huge.yaml: larger than the limit of {MAX_ROBOT_FILE_BYTES} bytes'):
        load_robot(str(path))
    with pytest.raises(ConfigError, match='larger than the limit'):
        parse_robot_yaml('x' * (MAX_ROBOT_FILE_BYTES + 1), 'big.yaml')


def test_deep_nesting_is_refused(tmp_path):
    deep = 'a: ' + '[' * 200 + ']' * 200 + '\n'
    with pytest.raises(ConfigError, match=f'deep.yaml, line 1: nesting deeper than {MAX_ROBOT_NESTING} levels'):
        load_robot(str(write(tmp_path, deep, 'deep.yaml')))
    # 100k levels would overflow the recursion of a plain composer
    with pytest.raises(ConfigError, match='nesting deeper'):
        parse_robot_yaml('[' * 100000 + ']' * 100000, 'deeper.yaml')


def test_binary_files_are_refused(tmp_path):
    path = tmp_path / 'bin.yaml'
    path.write_bytes(b'name: \xff\xfe\n')
    with pytest.raises(ConfigError, match='bin.yaml: not UTF-8 text'):
        load_robot(str(path))


@pytest.mark.parametrize('keep', [1, 2, 3])
def test_robots_that_cannot_be_fully_constrained_are_refused(keep):
    data = yaml.safe_load(bundled_text())
    data['chains'] = data['chains'][:keep]
    with pytest.raises(ConfigError, match=rf'robot\.chains: {keep} chain\(s\) cannot fully constrain a 3-DOF '
                                          r'platform \(cables only pull: at least 4 are needed\)'):
        robot_from_dict(data, source='robot')


@pytest.mark.parametrize('name', ['../../etc/passwd', 'a/b', 'lab 4', 'lab.4prpr', 'x' * 65, 'über', 'a\nb'])
def test_robot_names_are_restricted_to_safe_characters(name):
    data = yaml.safe_load(bundled_text())
    data['name'] = name
    with pytest.raises(ConfigError, match=r'robot\.name: .* is not a robot name: use 1-64 letters, digits'):
        robot_from_dict(data, source='robot')


def test_safe_robot_names_are_accepted():
    data = yaml.safe_load(bundled_text())
    for name in ('lab_4prpr', 'Rig-2', 'x' * 64):
        data['name'] = name
        assert robot_from_dict(data).name == name


# ----- CLI output paths: refused before the work starts ------------------------------------------------

def _refused(capsys, argv, needle):
    t0 = time.perf_counter()
    code = cli.main(argv)
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 2, err
    assert needle in err and 'Traceback' not in err, err
    return elapsed


@pytest.mark.parametrize('command', [
    ['workspace', 'paper_4rpr', '--grid', '3', '3'],
    ['figure', 'paper'],
    ['figure', 'closure', 'paper_4rpr', '--slider', 'slider1'],
])
def test_output_folders_that_are_files_are_refused_up_front(tmp_path, capsys, command):
    blocker = tmp_path / 'not_a_folder'
    blocker.write_text('x')
    _refused(capsys, command + ['--out', str(blocker)], f"--out: '{blocker}' exists and is not a folder")
    _refused(capsys, command + ['--out', str(blocker / 'sub')], 'is not a folder')
    assert blocker.read_text() == 'x' and not list(tmp_path.glob('*.png'))


def test_output_files_are_checked_up_front(tmp_path, capsys):
    folder = tmp_path / 'a_folder'
    folder.mkdir()
    elapsed = _refused(capsys, ['report', '--out', str(folder)], f"--out: '{folder}' is a folder, not a file")
    assert elapsed < 5.0  # refused before the report (minutes of computation) is built
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    _refused(capsys, ['demo', '--out', str(blocker / 'demo.png')], 'cannot be created')
