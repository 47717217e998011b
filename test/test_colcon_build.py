"""Build the package with colcon in a temporary workspace and check what `ros2 run` would see."""

import os
import pathlib
import shutil
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent
EXECUTABLES = ('trajectory_node', 'vdc_controller', 'wheel_base_driver', 'dynamixel_arm_driver',
               'pybullet_sim')
IGNORE = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', 'results',
                                '__pycache__', '*.egg-info', '.pytest_cache', '.hypothesis')


@pytest.fixture(scope='module')
def install_dir(tmp_path_factory):
    colcon = shutil.which('colcon') or str(pathlib.Path(sys.executable).parent / 'colcon')
    if not os.path.exists(colcon):
        pytest.skip('colcon is not installed')
    ws = tmp_path_factory.mktemp('ws')
    shutil.copytree(REPO, ws / 'src' / 'vdc_mm_control', ignore=IGNORE)
    env = dict(os.environ)
    env['PATH'] = str(pathlib.Path(sys.executable).parent) + os.pathsep + env.get('PATH', '')
    proc = subprocess.run([colcon, 'build', '--base-paths', 'src', '--event-handlers',
                           'console_direct-'], cwd=ws, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / 'install' / 'vdc_mm_control'


def test_executables_where_ros2_run_looks(install_dir):
    lib = install_dir / 'lib' / 'vdc_mm_control'
    for exe in EXECUTABLES:
        path = lib / exe
        assert path.is_file(), f'{exe} missing from {lib}'
        assert os.access(path, os.X_OK), f'{exe} is not executable'


def test_data_files_installed(install_dir):
    share = install_dir / 'share' / 'vdc_mm_control'
    assert (share / 'package.xml').is_file()
    assert (share / 'urdf' / 'vdc_mobile_manipulator.urdf').is_file()
    assert sorted(p.name for p in (share / 'config').glob('*.yaml')) == sorted(
        p.name for p in (REPO / 'config').glob('*.yaml'))
    assert sorted(p.name for p in (share / 'launch').glob('*.launch.py')) == sorted(
        p.name for p in (REPO / 'launch').glob('*.launch.py'))
    marker = install_dir / 'share' / 'ament_index' / 'resource_index' / 'packages'
    assert (marker / 'vdc_mm_control').is_file()


def test_installed_package_finds_its_share(install_dir):
    site = next((install_dir / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = str(install_dir)
    env['PYTHONPATH'] = str(site)
    code = ('import vdc_mm_control.resources as r, vdc_mm_control as p; '
            'print(r.default_urdf()); print(p.__file__)')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         cwd=str(install_dir), timeout=60)
    assert out.returncode == 0, out.stderr
    urdf, module = out.stdout.split()
    assert urdf == str(install_dir / 'share' / 'vdc_mm_control' / 'urdf' /
                       'vdc_mobile_manipulator.urdf')
    assert module.startswith(str(site))


def test_installed_executable_runs_and_validates(install_dir):
    site = next((install_dir / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = str(install_dir)
    env['PYTHONPATH'] = str(site)
    exe = install_dir / 'lib' / 'vdc_mm_control' / 'vdc_controller'
    out = subprocess.run([sys.executable, str(exe), '--ros-args', '-p',
                          'controller_type:=bogus'], env=env, capture_output=True, text=True,
                         cwd=str(install_dir), timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert 'controller_type' in out.stderr
