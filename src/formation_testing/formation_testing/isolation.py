"""Keep ROS 2 test traffic on this machine and apart from other runs.

:func:`isolate` sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and gives the run a
``ROS_DOMAIN_ID`` of its own: the first id in 1..100 whose lock file no other process holds
(starting from one derived from the pid), held until the process exits. Call it before the
first ``rclpy.init``; subprocesses inherit the environment.

It also removes Fast DDS's zombie shared-memory files (:func:`clean_zombie_shm`): processes
killed with SIGKILL, as the fault tests and an interrupted run do, leave their ports and
segments in ``/dev/shm``, and a later participant that reuses such a port can block for ever
inside Fast DDS, where no Python signal (pytest-timeout) reaches it.
"""

import fcntl
import os
import re
import socket
import tempfile
import time

_held = {}


def claim_domain_id(first=1, last=100):
    """Lock and return a free ROS domain id; ``RuntimeError`` when all are taken.

    Parameters
    ----------
    first, last : int, optional
        The range of ROS domain ids to choose from, inclusive.
    """
    if 'fd' in _held:
        return _held['id']
    count = last - first + 1
    offset = os.getpid() % count
    for k in range(count):
        domain = first + (offset + k) % count
        path = os.path.join(tempfile.gettempdir(), f'formation-ros-domain-{domain}.lock')
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held.update(fd=fd, id=domain)
        return domain
    raise RuntimeError(f'every ROS domain id in {first}..{last} is in use by another test run')


#: Fast DDS's shared-memory files: a segment or a port, and the ``_el``/``_sl`` lock file that
#: its owner holds (flock) for as long as it lives
_SHM_FILE = re.compile(r'^fastrtps_(port\d{1,5}|[0-9a-z]{16})(_el|_sl)?$')


def clean_zombie_shm(directory='/dev/shm', min_age=60.0, now=None):
    """Remove Fast DDS shared-memory files whose owner process is gone.

    A segment or port is a zombie when no live process holds its lock file: the rule of Fast
    DDS's own ``fastdds shm clean``, which looks only at lock files that are still there. A
    port or segment whose lock file is gone too (its owner closed it while others still had
    it open, or died) has no owner either and is removed as well. A zombie's files go: the
    lock files, the segment or port file and, for a port, its ``sem.<port>_mutex`` semaphore.
    Files younger than ``min_age`` seconds are left alone, so a participant that is being
    created right now is never touched; a live process keeps its mapping of a removed file.

    Parameters
    ----------
    directory : str
        Where the files live (``/dev/shm`` on Linux).
    min_age : float
        s; only files last modified at least this long ago are removed.
    now : float, optional
        The current time (``time.time()`` when not given), s since the epoch.

    Returns
    -------
    int
        How many zombie segments and ports were removed.
    """
    now = time.time() if now is None else now
    try:
        names = set(os.listdir(directory))
    except OSError:
        return 0
    bases = {m.group(1) for m in map(_SHM_FILE.match, names) if m}
    removed = 0
    for base in sorted(bases):
        stem = f'fastrtps_{base}'
        files = [os.path.join(directory, n) for n in (stem, f'{stem}_el', f'{stem}_sl')
                 if n in names]
        try:
            if any(now - os.stat(f).st_mtime < min_age for f in files):
                continue
        except OSError:                 # gone meanwhile
            continue
        if any(_locked(f) for f in files if not f.endswith(stem)):
            continue
        if base.startswith('port'):
            files.append(os.path.join(directory, f'sem.{stem}_mutex'))
        for path in files:
            try:
                os.remove(path)
            except OSError:
                pass
        removed += 1
    return removed


def _locked(path):
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return True                     # cannot tell: leave it
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)                    # closing drops the probe's own lock
    return False


def isolate():
    """Set the discovery range and a private domain id in ``os.environ``; return the id.

    Zombie Fast DDS shared-memory files are removed first (:func:`clean_zombie_shm`).
    """
    clean_zombie_shm()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    domain = claim_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    return domain


def free_udp_port():
    """A UDP port on 127.0.0.1 that nothing is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def free_udp_ports(count):
    """``count`` distinct free UDP ports on 127.0.0.1.

    Parameters
    ----------
    count : int
        How many ports.
    """
    sockets = []
    try:
        for _ in range(count):
            probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            probe.bind(('127.0.0.1', 0))
            sockets.append(probe)
        return [s.getsockname()[1] for s in sockets]
    finally:
        for probe in sockets:
            probe.close()
