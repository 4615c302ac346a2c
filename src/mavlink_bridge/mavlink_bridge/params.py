"""Failsafe parameters set on a vehicle over the MAVLink parameter protocol (no rclpy).

A :class:`ParameterSession` holds what the bridge wants a vehicle's parameters to be (its
failsafes: ``GUID_TIMEOUT``, ``FS_GCS_*`` on ArduPilot; ``COM_OF_LOSS_T``, ``COM_OBL_RC_ACT``,
``NAV_DLL_ACT``, ``COM_DL_LOSS_T`` on PX4) and walks each one through the protocol:

1. read it (``PARAM_REQUEST_READ`` by name; the ``PARAM_VALUE`` gives the vehicle's value and
   its type), resent every ``retry`` seconds up to ``attempts`` times; a parameter with
   several names (a rename between firmware versions, ``MAV_GCS_SYSID`` / ``SYSID_MYGCS``)
   tries the next name when one gets no answer;
2. if the value differs, remember it as the original and ``PARAM_SET`` the wanted value with
   the type the vehicle reported, resent until a ``PARAM_VALUE`` reads it back;
3. done: ``ok`` when every parameter reads back as wanted, else ``failures`` says which and why.

:meth:`ParameterSession.restore_plan` lists what to set back (only what the session changed: a
value that already was the wanted one, e.g. left by a bridge that was killed, is not touched).
The caller sends the messages (:meth:`due` says what) and feeds every ``PARAM_VALUE`` to
:meth:`on_value`; values are plain numbers (decode them per autopilot first). Time is passed
in (s).
"""

from dataclasses import dataclass
import math

#: States of one parameter.
READ, SET, DONE, FAILED = 'read', 'set', 'done', 'failed'


def same_value(a, b):
    """Equal as a float32 parameter carries them.

    Parameters
    ----------
    a, b : float
        The two values (``b`` sets the scale of the tolerance).
    """
    return abs(float(a) - float(b)) <= 1e-4 * max(1.0, abs(float(b)))


@dataclass
class Entry:
    """One wanted parameter and where it is in the protocol.

    Attributes
    ----------
    names : tuple of str
        The names to try, in order.
    value : float
        What the bridge wants.
    name_index : int
        Index in ``names`` of the name being tried.
    state : str
        ``READ``, ``SET``, ``DONE`` or ``FAILED``.
    tries : int
        Sends of the current read or set so far.
    next_send : float
        Time of the next resend, s.
    original : float or None
        The vehicle's value before the bridge changed it.
    current : float or None
        The last value read.
    param_type : int or None
        ``MAV_PARAM_TYPE`` the vehicle reported.
    changed : bool
        The bridge set it (so it restores it).
    why : str
        Why it failed, for the report; empty otherwise.
    """

    names: tuple                 # the names to try, in order
    value: float                 # what the bridge wants
    name_index: int = 0
    state: str = READ
    tries: int = 0
    next_send: float = -math.inf
    original: float = None       # the vehicle's value before the bridge changed it
    current: float = None        # the last value read
    param_type: int = None
    changed: bool = False        # the bridge set it (so it restores it)
    why: str = ''

    @property
    def name(self):
        """The name being tried (``names[name_index]``)."""
        return self.names[self.name_index]


class ParameterSession:
    """The failsafe parameters of one vehicle.

    Parameters
    ----------
    wanted : sequence of (str, float)
        Parameter name (or names separated by ``|``, tried in order) and the value wanted.
    retry : float
        s between resends of a read or a set.
    attempts : int
        Sends of a read (per name) or a set before giving up.
    """

    def __init__(self, wanted=(), retry=1.0, attempts=5):
        if not (math.isfinite(retry) and retry > 0.0):
            raise ValueError(f'retry must be > 0 s, got {retry}')
        if int(attempts) != attempts or attempts < 1:
            raise ValueError(f'attempts must be a positive integer, got {attempts}')
        self.retry = float(retry)
        self.attempts = int(attempts)
        self.entries = []
        for names, value in wanted:
            if not math.isfinite(value):
                raise ValueError(f'{names}: the wanted value must be finite, got {value}')
            self.entries.append(Entry(tuple(str(names).split('|')), float(value)))

    def start(self):
        """Begin again (a new connection): read everything, forget what was read."""
        for entry in self.entries:
            entry.name_index = 0
            entry.state = READ
            entry.tries = 0
            entry.next_send = -math.inf
            entry.current = None
            entry.why = ''
            # the original (and whether the bridge changed it) survives a reconnection: a
            # value found equal to the wanted one after a link loss is still the bridge's

    # --- progress -----------------------------------------------------------------------
    @property
    def finished(self):
        """True when every parameter is done or failed."""
        return all(e.state in (DONE, FAILED) for e in self.entries)

    @property
    def ok(self):
        """Every parameter reads back as wanted."""
        return all(e.state == DONE for e in self.entries)

    @property
    def failures(self):
        """``'NAME: why'`` for every parameter that could not be set."""
        return [f'{e.name}: {e.why}' for e in self.entries if e.state == FAILED]

    def summary(self):
        """One line: every parameter with its value (and the original it replaced)."""
        parts = []
        for e in self.entries:
            if e.state == DONE:
                text = f'{e.name}={e.current:g}'
                if e.changed and e.original is not None:
                    text += f' (was {e.original:g})'
            elif e.state == FAILED:
                text = f'{e.name} FAILED ({e.why})'
            else:
                text = f'{e.name}={e.value:g}?'
            parts.append(text)
        return ', '.join(parts)

    def status(self):
        """Short state for reports: ``'set'``, ``'setting'`` or the failures."""
        if not self.entries:
            return 'none'
        if self.ok:
            return 'set'
        if self.finished:
            return 'failed: ' + '; '.join(self.failures)
        return 'setting'

    # --- the protocol --------------------------------------------------------------------
    def due(self, now):
        """What to send now.

        Parameters
        ----------
        now : float
            Current time, s.

        Returns
        -------
        list of tuple
            ``('read', name)`` or ``('set', name, value, param_type)``.
        """
        actions = []
        for e in self.entries:
            if e.state not in (READ, SET) or now < e.next_send:
                continue
            if e.tries >= self.attempts:
                if e.state == READ and e.name_index + 1 < len(e.names):
                    e.name_index += 1           # another firmware's name for it
                    e.tries = 0
                elif e.state == READ:
                    e.state = FAILED
                    e.why = (f'no PARAM_VALUE for {" or ".join(e.names)} after '
                             f'{self.attempts} requests each')
                    continue
                else:
                    e.state = FAILED
                    e.why = (f'reads back {e.current:g} after {self.attempts} PARAM_SETs of '
                             f'{e.value:g}')
                    continue
            e.tries += 1
            e.next_send = now + self.retry
            if e.state == READ:
                actions.append(('read', e.name))
            else:
                actions.append(('set', e.name, e.value, e.param_type))
        return actions

    def on_value(self, name, value, param_type, now):
        """A PARAM_VALUE from the vehicle (already decoded to a number).

        Parameters
        ----------
        name : str
            Parameter name.
        value : float
            Its value, decoded.
        param_type : int
            ``MAV_PARAM_TYPE``.
        now : float
            Receipt time, s.

        Returns
        -------
        bool
            True when it concerned one of the session's parameters.
        """
        for e in self.entries:
            if name != e.name:
                continue
            e.current = float(value)
            e.param_type = int(param_type)
            if same_value(value, e.value):
                if e.state in (READ, SET):
                    e.state = DONE
                    e.why = ''
            elif e.state in (READ, DONE):
                # differs: remember what the vehicle had (unless that is the bridge's own
                # earlier change) and set it; DONE: changed behind the bridge's back
                if not e.changed:
                    e.original = float(value)
                    e.changed = True
                e.state = SET
                e.tries = 0
                e.next_send = -math.inf
            return True
        return False

    def restore_plan(self):
        """``(name, original, param_type)`` of every parameter the session changed."""
        return [(e.name, e.original, e.param_type) for e in self.entries
                if e.changed and e.original is not None and e.param_type is not None]
