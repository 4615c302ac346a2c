"""Start node processes for tests and make sure none outlives the test."""

import ctypes
import os
import signal
import subprocess
import time

from formation_core.paths import executable  # noqa: F401  (re-exported for tests)


def _die_with_parent():
    """In the child: ask the kernel for SIGTERM when the parent exits (Linux only)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class ProcessGroup:
    """Processes started by a test; :meth:`stop_all` ends them (SIGINT, then SIGKILL)."""

    def __init__(self):
        self.processes = []

    def start(self, args, env=None, log=None, **kwargs):
        """Start ``args`` in its own process group.

        stdout/stderr are captured as text (read them with ``communicate`` or :meth:`stop`),
        or, with ``log`` (a path), written to that file: use it for long-running processes,
        whose output would otherwise fill the pipe and stall them. The child gets SIGTERM if
        this process dies first (Linux ``PR_SET_PDEATHSIG``), so no node outlives its owner.

        Parameters
        ----------
        args : sequence of str
            The command line.
        env : dict, optional
            Variables set on top of this process's environment.
        log : str or os.PathLike, optional
            File the output is appended to instead of being captured.
        **kwargs
            Passed on to :class:`subprocess.Popen`.
        """
        full_env = dict(os.environ)
        full_env.update(env or {})
        if log is not None:
            with open(log, 'ab') as stream:
                process = subprocess.Popen(args, env=full_env, stdout=stream,
                                           stderr=subprocess.STDOUT, start_new_session=True,
                                           preexec_fn=_die_with_parent, **kwargs)
        else:
            process = subprocess.Popen(args, env=full_env, stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, text=True,
                                       start_new_session=True, preexec_fn=_die_with_parent,
                                       **kwargs)
        self.processes.append(process)
        return process

    @staticmethod
    def stop(process, timeout=5.0):
        """SIGINT the process group, wait up to ``timeout``, then SIGKILL; return (out, err).

        Parameters
        ----------
        process : subprocess.Popen
            A process started by :meth:`start`.
        timeout : float, optional
            How long to wait after SIGINT, and again after SIGKILL, s.
        """
        if process.poll() is None:
            try:
                os.killpg(process.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        try:
            return process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            return process.communicate(timeout=timeout)

    def stop_all(self, timeout=5.0):
        """Stop every process still running.

        Parameters
        ----------
        timeout : float, optional
            Time for all of them together, s (at least 0.5 s each).
        """
        deadline = time.monotonic() + timeout
        for process in self.processes:
            self.stop(process, max(0.5, deadline - time.monotonic()))
        self.processes.clear()
