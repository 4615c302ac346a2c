"""Zombie Fast DDS shared-memory files and the hang backstop of the pytest plugin."""

import fcntl
import os
import subprocess
import sys
import textwrap
import time

from formation_testing.isolation import clean_zombie_shm
import pytest


def _port(directory, number, age, lock=True):
    names = [f'fastrtps_port{number}', f'sem.fastrtps_port{number}_mutex']
    names += [f'fastrtps_port{number}_el'] if lock else []
    for name in names:
        path = directory / name
        path.write_bytes(b'')
        os.utime(path, (time.time() - age, time.time() - age))
    return [directory / n for n in names]


def test_only_old_unlocked_files_are_removed(tmp_path):
    zombie = _port(tmp_path, 31915, age=600.0)
    young = _port(tmp_path, 31917, age=1.0)
    alive = _port(tmp_path, 31919, age=600.0)
    segment = [tmp_path / 'fastrtps_0123456789abcdef', tmp_path / 'fastrtps_0123456789abcdef_el']
    for path in segment:
        path.write_bytes(b'')
        os.utime(path, (time.time() - 600.0, time.time() - 600.0))
    other = tmp_path / 'lttng-ust-wait-6'
    other.write_bytes(b'')
    orphan = _port(tmp_path, 31921, age=600.0, lock=False)     # its lock file gone too
    holder = os.open(alive[2], os.O_RDONLY)      # a live owner holds the port's lock
    fcntl.flock(holder, fcntl.LOCK_EX)
    try:
        assert clean_zombie_shm(str(tmp_path)) == 3
    finally:
        os.close(holder)
    assert not any(p.exists() for p in zombie + segment + orphan)
    assert all(p.exists() for p in young + alive + [other])


def test_a_missing_directory_cleans_nothing(tmp_path):
    assert clean_zombie_shm(str(tmp_path / 'absent')) == 0


@pytest.mark.timeout(150)
def test_a_test_stuck_where_no_signal_reaches_ends_the_run(tmp_path):
    # SIGALRM blocked: pytest-timeout's signal never arrives, as in a thread stuck in C code
    (tmp_path / 'test_stuck.py').write_text(textwrap.dedent("""
        import signal
        import time


        def test_stuck():
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
            time.sleep(120)
    """))
    start = time.monotonic()
    result = subprocess.run(
        [sys.executable, '-m', 'pytest', '-p', 'formation_testing.pytest_plugin', '-q',
         '-p', 'no:cacheprovider', '-o', 'timeout=1', '-o', 'timeout_method=signal',
         '-o', 'timeout_backstop=2', 'test_stuck.py'],
        cwd=tmp_path, capture_output=True, text=True, timeout=110)
    assert result.returncode == 1
    assert time.monotonic() - start < 90      # not the 120 s of the sleep
    assert 'Timeout (0:00:03)!' in result.stderr
    assert 'in test_stuck' in result.stderr
