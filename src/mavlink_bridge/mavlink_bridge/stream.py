"""When to send which setpoint to one vehicle: the bridge's streaming rule.

- A fresh acceleration setpoint is sent at once, but only while the vehicle accepts setpoints
  (connected, armed, setpoint mode, in the air); otherwise it is dropped.
- While accepting, something goes out at least every ``1 / min_rate`` seconds: the last
  setpoint again while it is younger than ``setpoint_timeout``, else a brake (zero-velocity
  target). The owner asks every ``tick`` seconds, and waiting for a full period would make a
  gap a period plus up to one tick (0.52 s at 2 Hz with a 50 Hz tick: below PX4's 2 Hz). So
  the floor sends on the first tick at least ``period - 1.5 tick`` after the last message:
  gaps are at most ``period - tick / 2`` on time and stay within the period with up to half
  a tick of timer jitter (0.48 s, 2.08 Hz, for 2 Hz at 50 Hz). The switch to braking is
  reported once (``holding`` becomes true) instead of replaying a stale acceleration, which
  ArduPilot would keep integrating for ``GUID_TIMEOUT``.
- While a stream is required without accepting setpoints (PX4 before and in OFFBOARD, on the
  ground or on its way up), the brake goes out at the same floor rate: PX4 leaves OFFBOARD
  when the stream stops and refuses to enter it without one.

Time is passed in (s); nothing is sent from here: :meth:`SetpointStream.due` says what to send.
"""

import math

#: What :meth:`SetpointStream.due` asks for.
ACCELERATION = 'acceleration'
BRAKE = 'brake'


class SetpointStream:
    """Streaming state of one vehicle.

    Parameters
    ----------
    setpoint_timeout : float
        Age, s, after which the last setpoint is stale and the vehicle gets a brake instead.
    min_rate : float
        Floor of the stream rate, Hz (>= 2, PX4's OFFBOARD rule).
    tick : float
        s between the owner's :meth:`due` calls (0: unknown, send after a full period).
    """

    def __init__(self, setpoint_timeout=0.5, min_rate=4.0, tick=0.0):
        self.configure(setpoint_timeout, min_rate, tick)
        self.last_setpoint = None      # (time, acceleration NED)
        self.last_sent = -math.inf
        self.holding = False

    def configure(self, setpoint_timeout, min_rate, tick=0.0):
        """Change the timeout (s), the floor rate (Hz) and the caller's tick period (s).

        Parameters
        ----------
        setpoint_timeout : float
            Age after which a setpoint is no longer repeated, s, positive.
        min_rate : float
            Lowest rate at which something is sent, Hz, at least 2.
        tick : float, optional
            Period of the caller's tick, s, non-negative.
        """
        if not math.isfinite(setpoint_timeout) or setpoint_timeout <= 0.0:
            raise ValueError(f'setpoint_timeout must be > 0 s, got {setpoint_timeout}')
        if not math.isfinite(min_rate) or min_rate < 2.0:
            raise ValueError(f'min_setpoint_rate must be >= 2 Hz, got {min_rate}')
        if not math.isfinite(tick) or tick < 0.0:
            raise ValueError(f'tick must be >= 0 s, got {tick}')
        self.setpoint_timeout = float(setpoint_timeout)
        self.period = 1.0 / float(min_rate)
        self.tick = float(tick)
        # the tick that sends is then the one before the period ends, with half a tick to spare
        self._due_after = max(self.period - 1.5 * self.tick, 0.0)

    def offer(self, acceleration, now, accepting):
        """A new setpoint from the controller.

        Parameters
        ----------
        acceleration : tuple of 3 floats
            Finite acceleration, m/s^2 (the frame is the caller's: NED for the bridge).
        now : float
            s.
        accepting : bool
            The vehicle accepts setpoints now.

        Returns
        -------
        bool
            True: send it now (then call :meth:`sent`); False: dropped.
        """
        if not accepting:
            return False
        self.last_setpoint = (now, tuple(acceleration))
        self.holding = False
        return True

    def fresh(self, now):
        """The last setpoint is younger than ``setpoint_timeout``.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        return (self.last_setpoint is not None
                and now - self.last_setpoint[0] <= self.setpoint_timeout)

    def due(self, now, accepting, stream_required=False):
        """What to send at ``now`` to keep the stream alive, if anything.

        Parameters
        ----------
        now : float
            Current time, s.
        accepting : bool
            The vehicle acts on setpoints now.
        stream_required : bool, optional
            The autopilot needs a stream even so (PX4 in OFFBOARD and before switching
            to it).

        Returns
        -------
        tuple or None
            ``(ACCELERATION, a)`` to repeat the last setpoint, ``(BRAKE, None)`` to send the
            brake, None for nothing. ``holding`` tells whether a brake replaced setpoints.
        """
        if accepting:
            if self.fresh(now):
                if now - self.last_sent >= self._due_after:
                    return ACCELERATION, self.last_setpoint[1]
                return None
            if not self.holding:
                self.holding = True
                return BRAKE, None
        else:
            self.holding = False
            self.last_setpoint = None
            if not stream_required:
                return None
        if now - self.last_sent >= self._due_after:
            return BRAKE, None
        return None

    def sent(self, now):
        """Record that something went out at ``now``.

        Parameters
        ----------
        now : float
            Time it went out, s.
        """
        self.last_sent = now
