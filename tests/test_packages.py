"""The workspace: real ament_python packages that colcon builds and pip installs."""

import ast
import configparser
from dataclasses import dataclass
import graphlib
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

from conftest import BIN, ROOT
import pytest

PACKAGES = ['mp_msgs_py', 'mp_sim', 'mp_tracker', 'mp_planner', 'mp_pursuit', 'mp_bringup']
# Console scripts that print usage with --help (the nodes start instead; see node tests).
CLI_TOOLS = {'mp_msgs_py': ['check_scenario'],
             'mp_bringup': ['marco_polo', 'bag_summary', 'bag_reindex', 'mission_benchmark']}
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


# --- The import graph against the manifests -------------------------------------------------

ROS_PACKAGES = {'rclpy', 'ament_index_python', 'builtin_interfaces', 'rcl_interfaces',
                'rosidl_runtime_py', 'rosbag2_py', 'launch', 'launch_ros', 'tf2_ros'}
"""ROS packages whose Python module is the package itself (their rosdep key is the name)."""

ROSDEP_KEYS = {
    'distributed': 'python3-distributed-pip',  # from PyPI (Dask): rosdep's pip key
    'matplotlib': 'python3-matplotlib',
    'networkx': 'python3-networkx',
    'numpy': 'python3-numpy',
    'PIL': 'python3-pil',
    'psutil': 'python3-psutil',
    'rosbags': 'python3-rosbags-pip',  # from PyPI: rosdep's pip key
    'scipy': 'python3-scipy',
    'shapely': 'python3-shapely',
    'tqdm': 'python3-tqdm',
    'yaml': 'python3-yaml',
}
"""Third-party Python modules and the rosdep key a package.xml names them by."""

ALLOWED_FIRST_PARTY = {
    'mp_msgs_py': set(),  # the contract knows no stage
    'mp_sim': {'mp_msgs_py'},  # the world knows nothing of the brains
    'mp_tracker': {'mp_msgs_py'},  # the tracker neither plans nor steers
    'mp_pursuit': {'mp_msgs_py'},
    'mp_planner': {'mp_msgs_py', 'mp_pursuit'},  # it asks the interception solver for times
    'mp_bringup': set(PACKAGES) - {'mp_bringup'},  # the composition root
}
"""The architecture's arrows (docs: shared/design/architecture.md): what each may import."""

RUNTIME_ONLY = {'mp_bringup': dict.fromkeys(
    ('mp_sim', 'mp_tracker', 'mp_planner', 'mp_pursuit'),
    'the launcher starts their nodes as processes')}
"""Dependencies a package has without (only) importing them: package -> {key: reason}."""

ROS_GLUE = {
    'mp_msgs_py/conversions.py': 'the codecs between the domain types and ROS messages',
    'mp_msgs_py/cdr.py': 'reads the fields of serialized ROS messages, by message type',
    'mp_msgs_py/markers.py': 'builds visualization_msgs MarkerArrays for RViz',
    'mp_msgs_py/qos.py': "the contract's rclpy QoS profiles",
    'mp_msgs_py/lockstep.py': 'the lockstep gate waits on rclpy guard conditions',
    'mp_msgs_py/startup.py': "reports a node's matched endpoints (rclpy) as DiagnosticStatus",
    'mp_msgs_py/nodes.py': "every node's main loop (rclpy init, executor, shutdown)",
    'mp_msgs_py/parameters.py': 'declares ROS parameters (rcl_interfaces descriptors)',
    'mp_bringup/launcher.py': 'finds node executables in the ament index, as ros2 run does, '
                              'and follows a sim on another host on /clock',
    'mp_bringup/runner.py': "steps the stages through their ports (the nodes' messages)",
    'mp_bringup/parameter_table.py': 'creates each node to read back its declared parameters',
}
"""Modules that are neither nodes (``*_node.py``) nor cores, and why they need ROS."""

GLUE_NAMES = {
    'ports.py': "a stage's topic bindings (mp_msgs_py/ports.py: every stage package has one)",
}
"""Module names that are ROS glue in every package, and why (besides ``*_node.py``)."""


@dataclass(frozen=True)
class Import:
    """One import statement: which file and line imports which top-level module."""

    module: str
    path: str
    line: int

    def __str__(self) -> str:
        return f'{self.path}:{self.line} ({self.module})'


def is_ros_package(top: str) -> bool:
    """Return whether a top-level module is a ROS package (rclpy, a message package, ...)."""
    return top in ROS_PACKAGES or top.endswith(('_msgs', '_interfaces'))


def package_modules(package: str) -> list[Path]:
    """Return every module of ``package`` (its Python package, not setup.py)."""
    return sorted((ROOT / 'src' / package / package).rglob('*.py'))


def _type_checking(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Name) and test.id == 'TYPE_CHECKING') or (
        isinstance(test, ast.Attribute) and test.attr == 'TYPE_CHECKING')


def module_imports(path: Path, base: Path = ROOT) -> list[Import]:
    """Return the absolute imports of a module, at any depth, but not type-checking-only ones."""
    rel = path.relative_to(base).as_posix()
    found = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.Import):
            found.extend(Import(a.name.split('.')[0], rel, node.lineno) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            found.append(Import(node.module.split('.')[0], rel, node.lineno))
        for child in ast.iter_child_nodes(node):
            if not _type_checking(child):
                visit(child)
    visit(ast.parse(path.read_text(), str(path)))
    return found


def dependency_key(top: str) -> str | None:
    """Return the package.xml name of a top-level module; '' for the standard library."""
    if top in sys.stdlib_module_names:
        return ''
    if top in PACKAGES or is_ros_package(top):
        return top
    return ROSDEP_KEYS.get(top)


def imported_dependencies(package: str) -> dict[str, list[Import]]:
    """Return every dependency of ``package``'s modules (rosdep key -> where imported)."""
    deps: dict[str, list[Import]] = {}
    for path in package_modules(package):
        for imp in module_imports(path):
            key = dependency_key(imp.module)
            if key and key != package:
                deps.setdefault(key, []).append(imp)
    return deps


def exec_depends(package: str) -> list[str]:
    xml = ET.parse(ROOT / 'src' / package / 'package.xml').getroot()
    return [d.text.strip() for d in xml.iter('exec_depend')]


def test_every_package_is_scanned():
    assert sorted(p.name for p in (ROOT / 'src').iterdir() if (p / 'package.xml').is_file()) \
        == sorted(PACKAGES)
    for package in PACKAGES:
        assert len(package_modules(package)) > 1, package


def test_module_imports_reads_every_kind_of_import(tmp_path):
    src = tmp_path / 'src' / 'p'
    src.mkdir(parents=True)
    (src / 'm.py').write_text(
        'import os.path, numpy as np\nfrom shapely.geometry import Point\n'
        'from . import sibling\nfrom .x import y\nfrom typing import TYPE_CHECKING\n'
        'if TYPE_CHECKING:\n    import rclpy\n'
        'def f():\n    from std_msgs.msg import String\n    return String\n')
    found = module_imports(src / 'm.py', tmp_path)
    assert found[0].path == 'src/p/m.py'
    assert [(i.module, i.line) for i in found] == [
        ('os', 1), ('numpy', 1), ('shapely', 2), ('typing', 5), ('std_msgs', 9)]
    assert {dependency_key(i.module) for i in found} == {
        '', 'python3-numpy', 'python3-shapely', 'std_msgs'}


def test_every_import_resolves_to_a_known_dependency():
    unknown = [imp for package in PACKAGES for path in package_modules(package)
               for imp in module_imports(path) if dependency_key(imp.module) is None]
    assert not unknown, (
        'imports of modules that are neither the standard library, nor a workspace or ROS '
        'package, nor in ROSDEP_KEYS (add their rosdep key there and to package.xml): '
        + ', '.join(map(str, unknown)))


@pytest.mark.parametrize('package', PACKAGES)
def test_exec_depends_are_exactly_the_imports(package):
    declared = exec_depends(package)
    assert len(declared) == len(set(declared)), f'{package}/package.xml lists a duplicate'
    imported = imported_dependencies(package)
    expected = set(imported) | set(RUNTIME_ONLY.get(package, {}))
    problems = [f'{package}/package.xml lacks <exec_depend>{key}</exec_depend>, imported at '
                + ', '.join(map(str, imported[key]))
                for key in sorted(expected - set(declared))]
    problems += [f'{package}/package.xml lists <exec_depend>{key}</exec_depend>, which no '
                 f'module of {package} imports' for key in sorted(set(declared) - expected)]
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('package', PACKAGES)
def test_imports_follow_the_architecture(package):
    wrong = [f'{imp} imports {imp.module}, which {package} may not import (allowed: '
             f'{sorted(ALLOWED_FIRST_PARTY[package]) or "no other package"})'
             for key, where in imported_dependencies(package).items()
             if key in PACKAGES and key not in ALLOWED_FIRST_PARTY[package] for imp in where]
    assert not wrong, '\n'.join(wrong)


def test_the_package_graph_has_no_cycle():
    graph = {package: {key for key in imported_dependencies(package) if key in PACKAGES}
             for package in PACKAGES}
    try:
        order = list(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as err:
        pytest.fail(f'the packages import each other in a cycle: {" -> ".join(err.args[1])}')
    assert order[0] == 'mp_msgs_py' and order[-1] == 'mp_bringup'


def test_colcon_meta_matches_the_manifests():
    meta = json.loads((ROOT / 'colcon.meta').read_text())['names']
    assert sorted(meta) == sorted(PACKAGES)
    for package in PACKAGES:
        listed = meta[package].get('dependencies', [])
        assert len(listed) == len(set(listed)), f'colcon.meta: {package} lists a duplicate'
        manifest = {d for d in exec_depends(package) if d in PACKAGES}
        assert set(listed) == manifest, (
            f'colcon.meta gives {package} the dependencies {sorted(listed)}, its package.xml '
            f'{sorted(manifest)}')


# --- ROS-free cores -----------------------------------------------------------------------

def is_glue(rel: str) -> bool:
    """Return whether a module (``pkg/name.py`` under src/pkg) may use ROS."""
    name = rel.rsplit('/', 1)[-1]
    return name.endswith('_node.py') or name in GLUE_NAMES or rel in ROS_GLUE


def core_modules() -> list[str]:
    """Return every core module as ``pkg/sub/name.py`` (relative to its package's folder)."""
    return [path.relative_to(ROOT / 'src' / package).as_posix()
            for package in PACKAGES for path in package_modules(package)
            if not is_glue(path.relative_to(ROOT / 'src' / package).as_posix())]


def dotted(rel: str) -> str:
    """Return the module name of ``pkg/sub/name.py``."""
    parts = rel.removesuffix('.py').split('/')
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def test_core_modules_import_no_ros():
    """Every module but the nodes and the listed glue is plain Python (AST, any depth)."""
    assert len(core_modules()) > 25  # the rule covers the cores, not a hand-picked few
    wrong = [str(imp) for rel in core_modules()
             for imp in module_imports(ROOT / 'src' / rel.split('/')[0] / rel)
             if is_ros_package(imp.module)]
    assert not wrong, ('core modules (neither *_node.py nor in ROS_GLUE) that import ROS: '
                       + ', '.join(wrong))


@pytest.mark.parametrize('rel', sorted(ROS_GLUE))
def test_every_glue_module_needs_ros(rel):
    """The exceptions stay few: a listed module that no longer uses ROS leaves the list."""
    path = ROOT / 'src' / rel.split('/')[0] / rel
    assert path.is_file(), f'{rel} is listed in ROS_GLUE but does not exist'
    ports = any(isinstance(n, ast.ImportFrom) and (n.module or '').endswith('.ports')
                for n in ast.walk(ast.parse(path.read_text())))
    assert ports or any(is_ros_package(imp.module) for imp in module_imports(path)), (
        f'{rel} imports no ROS package (nor ports): it is a core, remove it from ROS_GLUE')


_PROBE = r"""
import importlib, json, os, sys
# The slow third-party libraries, loaded once (checked below: they bring no ROS).
for lib in ('numpy', 'scipy', 'shapely', 'shapely.geometry', 'networkx', 'yaml',
            'matplotlib'):
    importlib.import_module(lib)
results = {'<third-party>': sorted({m.split('.')[0] for m in sys.modules})}
for name in sys.argv[1:]:
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # a fresh copy of the process above, for this module alone
        os.close(read)
        try:
            importlib.import_module(name)
            out = sorted({m.split('.')[0] for m in sys.modules})
        except BaseException as err:
            out = 'error: ' + repr(err)
        with os.fdopen(write, 'w') as f:
            json.dump(out, f)
        os._exit(0)
    os.close(write)
    with os.fdopen(read) as f:
        results[name] = json.load(f)
    os.waitpid(pid, 0)
print(json.dumps(results))
"""


def test_importing_a_core_module_pulls_in_no_rclpy():
    """Transitively: importing any core module alone leaves rclpy out of sys.modules.

    (ROS message packages may come in through a first-party module: the bag reader decodes
    with the topics' codecs. Only direct imports of them are kept out, above.)
    """
    modules = [dotted(rel) for rel in core_modules()]
    proc = subprocess.run([sys.executable, '-c', _PROBE, *modules], capture_output=True,
                          text=True, timeout=240, cwd=ROOT,
                          env={**os.environ, 'MPLBACKEND': 'Agg'})
    assert proc.returncode == 0, proc.stderr
    results = json.loads(proc.stdout)
    assert 'rclpy' not in results.pop('<third-party>')
    assert sorted(results) == sorted(modules)
    failed = {name: loaded for name, loaded in results.items() if isinstance(loaded, str)}
    assert not failed, failed
    assert 'mp_planner' in results['mp_planner.coordinator']  # it did import something
    wrong = {name: sorted(m for m in loaded if is_ros_package(m))
             for name, loaded in results.items() if 'rclpy' in loaded}
    assert not wrong, f'core modules whose import loads rclpy (and with it): {wrong}'
