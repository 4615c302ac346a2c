"""`make setup`: idempotent when nothing changed, and clear about the step that failed."""

import os
import pathlib
import subprocess
import time

import pytest

TOP = pathlib.Path(__file__).resolve().parents[1]
SETUP = TOP / 'tools' / 'setup.sh'


def _run(env=None, timeout=300):
    full_env = {k: v for k, v in os.environ.items() if k not in ('VIRTUAL_ENV', 'PYTHONPATH')}
    full_env.update(env or {})
    return subprocess.run(['bash', str(SETUP)], cwd=TOP, env=full_env, capture_output=True,
                          text=True, timeout=timeout)


def test_second_setup_reinstalls_nothing():
    stamp = TOP / '.venv' / '.formation_requirements.sha256'
    ready = TOP / 'install' / '.formation_ready'
    before = (stamp.stat().st_mtime_ns, ready.stat().st_mtime_ns)
    started = time.monotonic()
    result = _run()
    elapsed = time.monotonic() - started
    assert result.returncode == 0, result.stderr
    assert 'packages: up to date' in result.stdout
    assert 'build: up to date' in result.stdout
    assert 'installing' not in result.stdout and 'colcon build of' not in result.stdout
    assert (stamp.stat().st_mtime_ns, ready.stat().st_mtime_ns) == before
    print(f'second make setup took {elapsed:.2f} s')


def test_missing_python_names_the_step(tmp_path):
    result = _run({'PYTHON': str(tmp_path / 'python3.11'), 'VENV_DIR': str(tmp_path / 'venv')})
    assert result.returncode != 0
    assert 'step 1/4 (python) FAILED' in result.stderr
    assert 'what to do:' in result.stderr
    assert 'Traceback' not in result.stderr
    assert not (tmp_path / 'venv').exists()


def test_wrong_python_version_names_the_step(tmp_path):
    fake = tmp_path / 'python3.11'
    fake.write_text('#!/bin/sh\necho 3.9\n')
    fake.chmod(0o755)
    result = _run({'PYTHON': str(fake), 'VENV_DIR': str(tmp_path / 'venv')})
    assert result.returncode != 0
    assert 'step 1/4 (python) FAILED' in result.stderr and 'not 3.11' in result.stderr


def test_failed_pip_install_names_the_step(tmp_path):
    requirements = tmp_path / 'requirements.txt'
    requirements.write_text('formation-no-such-package-anywhere==0.0.1\n')
    venv = tmp_path / 'venv'
    # a workspace that was ready before: a failed install must take the marker away
    (tmp_path / 'install').mkdir()
    (tmp_path / 'install' / '.formation_ready').write_text('a build of the old packages\n')
    result = _run({'VENV_DIR': str(venv), 'REQUIREMENTS': str(requirements),
                   'LOG_DIR': str(tmp_path / 'log'), 'INSTALL_DIR': str(tmp_path / 'install')})
    assert result.returncode != 0
    assert 'step 3/4 (packages) FAILED' in result.stderr
    assert 'Traceback' not in result.stderr.split('FAILED')[-1]
    assert not (venv / '.formation_requirements.sha256').exists()
    assert not (tmp_path / 'install' / '.formation_ready').exists()


@pytest.mark.timeout(300)
def test_failed_build_is_not_reported_ready(tmp_path):
    src = tmp_path / 'src' / 'broken_pkg'
    src.mkdir(parents=True)
    (src / 'package.xml').write_text(
        '<?xml version="1.0"?>\n<package format="3"><name>broken_pkg</name>'
        '<version>0.0.1</version><description>broken on purpose</description>'
        '<maintainer email="formation@example.com">t</maintainer><license>Apache-2.0</license>'
        '<buildtool_depend>ament_cmake</buildtool_depend>'
        '<export><build_type>ament_cmake</build_type></export></package>\n')
    (src / 'CMakeLists.txt').write_text(
        'cmake_minimum_required(VERSION 3.8)\nproject(broken_pkg)\n'
        'find_package(ament_cmake REQUIRED)\nfind_package(no_such_dependency REQUIRED)\n'
        'ament_package()\n')
    install = tmp_path / 'install'
    result = _run({'SRC_DIR': str(tmp_path / 'src'), 'BUILD_DIR': str(tmp_path / 'build'),
                   'INSTALL_DIR': str(install), 'LOG_DIR': str(tmp_path / 'log')})
    assert result.returncode != 0
    assert 'step 4/4 (build) FAILED' in result.stderr
    assert 'broken_pkg' in result.stderr
    assert not (install / '.formation_ready').exists()
