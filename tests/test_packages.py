"""The workspace: real ament_python packages that colcon builds and pip installs."""

import configparser
from pathlib import Path
import shutil
import subprocess
import xml.etree.ElementTree as ET

from conftest import BIN, ROOT
import pytest

PACKAGES = ['mp_msgs_py', 'mp_sim', 'mp_tracker', 'mp_planner', 'mp_pursuit', 'mp_bringup']
# Console scripts that print usage with --help (the nodes start instead; see node tests).
CLI_TOOLS = {'mp_msgs_py': ['check_scenario'], 'mp_bringup': ['marco_polo', 'bag_summary']}
NODES = {'mp_sim': ['sim'], 'mp_bringup': ['recorder']}


def entry_points(package: str) -> list[str]:
    text = (ROOT / 'src' / package / 'setup.py').read_text()
    start = text.index("'console_scripts': [")
    block = text[start:text.index(']', start)]
    return [line.split('=')[0].strip(" '") for line in block.splitlines()[1:] if '=' in line]


@pytest.mark.parametrize('package', PACKAGES)
def test_package_manifest(package):
    root = ROOT / 'src' / package
    xml = ET.parse(root / 'package.xml').getroot()
    assert xml.get('format') == '3'
    assert xml.findtext('name') == package
    assert xml.find('export/build_type').text == 'ament_python'
    deps = [d.text for d in xml.iter('exec_depend')]
    assert 'rclpy' in deps
    if package != 'mp_msgs_py':
        assert 'mp_msgs_py' in deps
    assert (root / 'resource' / package).is_file()
    cfg = configparser.ConfigParser()
    cfg.read(root / 'setup.cfg')
    assert cfg['develop']['script_dir'] == f'$base/lib/{package}'
    assert cfg['install']['install_scripts'] == f'$base/lib/{package}'
    assert (root / package / '__init__.py').is_file()


@pytest.mark.parametrize('package', PACKAGES)
def test_console_scripts_are_installed(package):
    for exe in entry_points(package):
        assert (BIN / exe).is_file(), f'{exe} of {package} is not on the venv PATH'


@pytest.mark.parametrize('tool', [t for tools in CLI_TOOLS.values() for t in tools])
def test_tools_print_usage(tool):
    proc = subprocess.run([str(BIN / tool), '--help'], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f'usage: {tool}')


@pytest.mark.slow
def test_colcon_builds_the_workspace(tmp_path):
    colcon = BIN / 'colcon'
    if not colcon.exists():
        pytest.fail('colcon is not installed in the venv (requirements.txt pins it)')
    ws = tmp_path / 'ws'
    shutil.copytree(ROOT / 'src', ws / 'src', ignore=shutil.ignore_patterns(
        '*.egg-info', '__pycache__'))
    shutil.copy(ROOT / 'colcon.meta', ws / 'colcon.meta')
    proc = subprocess.run([str(colcon), 'build', '--base-paths', 'src'], cwd=ws,
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'Summary: 6 packages finished' in proc.stdout
    install = ws / 'install'
    for package in PACKAGES:
        share = install / package / 'share'
        assert (share / 'ament_index/resource_index/packages' / package).is_file()
        assert (share / package / 'package.xml').is_file()
        for exe in entry_points(package):
            # Where `ros2 run <package> <exe>` looks.
            assert (install / package / 'lib' / package / exe).is_file()
    assert sorted(p.name for p in (install / 'mp_msgs_py/share/mp_msgs_py/scenarios').iterdir()
                  ) == ['paper.yaml', 'paper_open.yaml']
    # The built executable runs against the built (not the venv's editable) package.
    check = install / 'mp_msgs_py/lib/mp_msgs_py/check_scenario'
    site = next(install.glob('mp_msgs_py/lib/python3*/site-packages'))
    env = {'PATH': str(BIN), 'PYTHONPATH': str(site), 'HOME': str(tmp_path)}
    proc = subprocess.run([str(check), 'paper'], capture_output=True, text=True, timeout=60,
                          env=env)
    assert proc.returncode == 0, proc.stderr
    assert str(site) in proc.stdout  # the scenario came from the built package


def test_requirements_pin_every_dependency():
    lines = [ln.strip() for ln in (ROOT / 'requirements.txt').read_text().splitlines()
             if ln.strip() and not ln.startswith('#')]
    assert all('==' in ln for ln in lines), [ln for ln in lines if '==' not in ln]
    names = {ln.split('==')[0].lower() for ln in lines}
    for needed in ['ros-jazzy-rclpy', 'ros-jazzy-common-interfaces', 'numpy', 'shapely',
                   'networkx', 'rosbags', 'matplotlib', 'pytest', 'pytest-timeout', 'ruff',
                   'colcon-common-extensions', 'mcap-ros2-support', 'hypothesis']:
        assert needed in names, needed


def test_ros_free_cores_do_not_import_rclpy():
    cores = ['mp_msgs_py/domain.py', 'mp_msgs_py/scenario.py', 'mp_sim/kinematics.py',
             'mp_sim/evaders.py', 'mp_sim/sensing.py', 'mp_sim/collision.py', 'mp_sim/world.py',
             'mp_bringup/run_data.py', 'mp_bringup/report.py', 'mp_bringup/bag.py']
    for rel in cores:
        pkg = rel.split('/')[0]
        text = (ROOT / 'src' / pkg / rel).read_text()
        assert 'import rclpy' not in text and 'from rclpy' not in text, rel


def test_no_topic_string_outside_the_contract():
    """Publishers and subscribers take names from mp_msgs_py.names, never a literal."""
    for path in (ROOT / 'src').rglob('*_node.py'):
        text = path.read_text()
        for call in ('create_publisher(', 'create_subscription('):
            for chunk in text.split(call)[1:]:
                args = chunk.split(')')[0]
                second = args.split(',')[1].strip() if ',' in args else ''
                assert not second.startswith(("'", '"')), f'{path.name}: {call}{args}'


def test_readme_names_its_two_commands():
    readme = (ROOT / 'README.md').read_text()
    assert 'bash scripts/main.sh' in readme and 'bash scripts/test.sh' in readme
    assert 'scripts/test.sh' in (ROOT / '.ci/run').read_text()
    assert Path(ROOT / 'scripts/main.sh').is_file()
