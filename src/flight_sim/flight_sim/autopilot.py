"""What a simulated flight controller decides: arming, modes, takeoff, land, setpoints, failsafes.

One :class:`Autopilot` per vehicle holds the discrete logic (the part that answers
``COMMAND_LONG``, reads ``SET_POSITION_TARGET_LOCAL_NED`` and external positions, and runs the
failsafes); the continuous part, the position/velocity controller that turns its targets into a
commanded acceleration, runs for the whole team at once in :func:`control`, over
:class:`ControlTargets` arrays whose rows the autopilots write.

It behaves like ArduPilot Copter (default) or PX4 where the ground station depends on it (see
``MAVLINK_NOTES.md``):

- ArduPilot, GUIDED: an acceleration target is integrated into a velocity (and a kinematic
  position) target, so with zero vertical acceleration the copter keeps its vertical speed; the
  last setpoint acts for ``GUID_TIMEOUT`` (parameter, 3 s, floor 0.1 s) and then the copter
  brakes and holds. The FORCE bit, or position and acceleration given together, is refused:
  brake and hold. ``NAV_TAKEOFF`` needs GUIDED, armed, on the ground and a ready EKF (else
  FAILED); like ``ModeGuided``'s takeoff submode, ``landed_state`` is TAKEOFF until the climb
  *target* reaches the height (the vehicle itself still lags below), and a setpoint during the
  takeoff overrides it.
- PX4, OFFBOARD: the mode switch needs a setpoint stream (any SET_POSITION_TARGET within
  ``COM_OF_LOSS_T``); when the stream stops for longer, armed, it does ``COM_OBL_RC_ACT`` (the
  RC modes 0-2 cannot run without RC, so ``NAV_RCL_ACT``: Return by default); an
  acceleration-only target is fed forward as it is. ``NAV_TAKEOFF`` altitude is AMSL; the
  takeoff ends (TAKEOFF -> LOITER) within ``takeoff_acceptance`` of the height and holds where
  it stops. After disarming, the mode last asked for comes back (OFFBOARD sticks), and a
  disarmed vehicle in OFFBOARD fails its pre-arm checks.
- Position source: a vehicle with its own (``external_nav`` False: GPS) is ready
  ``ready_delay`` after start. An indoor one (``external_nav``) needs VISION_POSITION_ESTIMATE or
  ODOMETRY (samples closer than 20 ms dropped, none before ``ekf_start_time``) and, on
  ArduPilot, the EKF origin (``SET_GPS_GLOBAL_ORIGIN``, lost before ``ekf_start_time``): without
  them its pre-arm checks fail ("PreArm: Need Position Estimate", "PreArm: AHRS: waiting for
  home") and arming is refused. An outage longer than ``ext_nav_timeout`` (longer with a
  velocity) loses the position; ``ekf_failsafe_delay`` later, armed in the air, the EKF
  failsafe lands (``FS_EKF_ACTION``; PX4 lands), and the mode stays LAND when it recovers.
- Ground-station loss: ArduPilot ``FS_GCS_ENABLE`` / ``FS_GCS_TIMEOUT`` on the heartbeats of
  ``MAV_GCS_SYSID`` (never before the first one; on the ground it disarms), PX4 ``NAV_DLL_ACT``
  / ``COM_DL_LOSS_T``; the mode stays what the failsafe chose after it clears.
- Both: setpoints act only in the setpoint mode in the air (ArduPilot: also during its own
  takeoff, which they end); takeoff climbs at ``takeoff_speed`` to the height and holds; LAND
  descends at ``land_speed`` and disarms after touchdown; RTL flies home at the current height
  and lands; disarming in the air is refused; an armed vehicle left on the ground disarms after
  ``disarm_delay``; the battery drains while the motors run.
- Heading: a target with yaw (type_mask bit 10 clear) turns the vehicle to that yaw, a target
  with only a yaw rate turns it at that rate, both at most ``max_yaw_rate``. A target that
  ignores yaw and yaw rate: ArduPilot hands the heading to ``WP_YAW_BEHAVIOR`` (default 2: the
  nose turns to the direction of travel, i.e. of the velocity target once it is faster than
  ``yaw_travel_speed``); PX4 keeps the heading it has. The autopilot's own takeoff, hold, brake
  and landing keep the heading.

Parameters (``GUID_TIMEOUT``, ``FS_GCS_*``, ``COM_OF_LOSS_T``, ...) live in
:attr:`Autopilot.params` (:mod:`flight_sim.params`) and act at once when set.

Frames: the logic works in world ENU (MAVLink values are converted at the message boundary);
time is passed in, s.
"""

from dataclasses import dataclass, field
import functools
import math

from formation_core import mavlink as mav
from formation_core.mavlink import mavlink
from formation_core.ned import ned_euler_to_enu, ned_to_enu, wrap_angle, yaw_ned_to_enu
import numpy as np

from flight_sim.battery import Battery, BatteryConfig
from flight_sim.params import ardupilot_params, ParameterTable, px4_params

ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
LANDING = mavlink.MAV_LANDED_STATE_LANDING

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED

#: Takeoff is complete this close to the requested height, m.
TAKEOFF_TOLERANCE = 0.05
#: ArduPilot's magic number that forces a disarm in the air.
FORCE_DISARM = 21196.0
#: Modes each simulated autopilot knows (others are refused).
ARDUPILOT_MODES = ('STABILIZE', 'ALT_HOLD', 'GUIDED', 'LOITER', 'LAND', 'BRAKE', 'RTL')
PX4_MODES = ('POSCTL', 'LOITER', 'OFFBOARD', 'LAND', 'TAKEOFF', 'RTL')
#: ArduCopter modes that need a position (the EKF failsafe lands them, FS_EKF_ACTION 1).
_POSITION_MODES = ('GUIDED', 'LOITER', 'BRAKE', 'RTL')
#: Failsafe actions by parameter value: ArduPilot FS_GCS_ENABLE; PX4 COM_OBL_RC_ACT (0-2 need
#: RC: NAV_RCL_ACT instead), NAV_RCL_ACT and NAV_DLL_ACT.
FS_GCS_ACTIONS = {1: 'rtl', 2: 'rtl', 3: 'rtl', 4: 'land', 5: 'land', 6: 'rtl', 7: 'brake'}
OBL_ACTIONS = {3: 'rtl', 4: 'land', 5: 'hold', 6: 'disarm', 7: 'disarm'}
LINK_ACTIONS = {1: 'hold', 2: 'rtl', 3: 'land', 5: 'disarm', 6: 'disarm'}
_NO_ARMING = ('LAND', 'TAKEOFF')
_FRAMES = (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
           mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
_BODY_FRAMES = (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
#: landed states in which setpoints act (ArduPilot: also during its own takeoff)
_ARDUPILOT_FLYING = (mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_TAKEOFF)
_PX4_FLYING = (mavlink.MAV_LANDED_STATE_IN_AIR,)
#: mav.target_groups of a type mask, kept (a setpoint stream repeats its mask)
_target_groups = functools.lru_cache(maxsize=256)(mav.target_groups)


@dataclass(frozen=True)
class AutopilotConfig:
    """Settings of the simulated flight controllers.

    Parameters
    ----------
    autopilot : str
        ``'ardupilot'`` (ArduCopter) or ``'px4'``.
    guid_timeout : float
        Initial ArduPilot ``GUID_TIMEOUT``: how long the last setpoint keeps acting, s.
    offboard_loss_timeout : float
        Initial PX4 ``COM_OF_LOSS_T``: setpoint silence that ends OFFBOARD, s.
    takeoff_speed, land_speed : float
        Vertical speeds of the autopilot's own takeoff and landing, m/s.
    max_speed, max_climb : float
        Limits of the horizontal and vertical velocity targets, m/s.
    brake_accel : float
        Deceleration of a brake-and-hold, m/s^2.
    position_gain, velocity_gain : float
        Gains of the position (1/s) and velocity (1/s) loops.
    max_position_error : float
        Largest position error the position loop acts on, m.
    ready_delay : float
        Time from start until the pre-arm checks can pass (sensor warm-up) and a vehicle with
        its own position source has one, s.
    disarm_delay : float
        An armed vehicle that does not take off disarms after this long, s (0: never).
    land_disarm_delay : float
        Disarm this long after touching down in LAND, s.
    takeoff_altitude : float
        Initial PX4 ``MIS_TAKEOFF_ALT``: takeoff height when param 7 is NaN, m.
    home_amsl : float
        Altitude of the home position above mean sea level, m (PX4 takeoff altitudes are AMSL).
    max_yaw_rate : float
        Fastest turn towards a heading, rad/s (ArduCopter ``ATC_SLEW_YAW``: 60 deg/s).
    yaw_travel_speed : float
        ArduPilot, yaw ignored: the nose turns to the velocity target above this speed, m/s
        (ArduCopter: 5 % of ``WPNAV_SPEED``).
    ekf_start_time : float
        s after start before the EKF takes an origin or external positions (ArduPilot drops
        both while EKF3 starts).
    ext_nav_timeout, ext_nav_velocity_timeout : float
        External-position outage, s, after which the EKF has no position (with a velocity in
        the samples: the longer one).
    ekf_failsafe_delay : float
        s without a position, armed in the air, before the EKF failsafe acts.
    takeoff_acceptance : float
        PX4: the takeoff ends this far below its height, m (it then holds where it stops).
    rtl_speed : float
        Horizontal speed of RTL towards home, m/s.
    prearm_display_period : float
        ArduPilot repeats a failing "PreArm:" text this often while disarmed, s.
    boot_time : float
        ArduPilot: s after start at which it finishes booting ("ArduPilot Ready") and goes
        back to its initial mode (STABILIZE) if disarmed, losing a mode set before (seen on
        SITL about 1.4 s after the first heartbeat); 0: not modelled.
    battery : BatteryConfig
    """

    autopilot: str = 'ardupilot'
    guid_timeout: float = 3.0
    offboard_loss_timeout: float = 1.0
    takeoff_speed: float = 0.5
    land_speed: float = 0.5
    max_speed: float = 10.0
    max_climb: float = 2.5
    brake_accel: float = 2.0
    position_gain: float = 1.0
    velocity_gain: float = 2.0
    max_position_error: float = 2.0
    ready_delay: float = 1.0
    disarm_delay: float = 10.0
    land_disarm_delay: float = 1.0
    takeoff_altitude: float = 2.5
    home_amsl: float = 100.0
    max_yaw_rate: float = math.radians(60.0)
    yaw_travel_speed: float = 0.5
    ekf_start_time: float = 1.0
    ext_nav_timeout: float = 7.0
    ext_nav_velocity_timeout: float = 10.0
    ekf_failsafe_delay: float = 0.9
    takeoff_acceptance: float = 0.4
    rtl_speed: float = 1.0
    prearm_display_period: float = 30.0
    boot_time: float = 0.0
    battery: BatteryConfig = field(default_factory=BatteryConfig)

    def __post_init__(self):
        mav.autopilot_id(self.autopilot)
        for name in ('guid_timeout', 'offboard_loss_timeout', 'takeoff_speed', 'land_speed',
                     'max_speed', 'max_climb', 'brake_accel', 'max_position_error',
                     'takeoff_altitude', 'max_yaw_rate', 'yaw_travel_speed', 'ext_nav_timeout',
                     'ext_nav_velocity_timeout', 'rtl_speed', 'prearm_display_period'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be finite and > 0, got {value}')
        for name in ('position_gain', 'velocity_gain', 'ready_delay', 'disarm_delay',
                     'land_disarm_delay', 'ekf_start_time', 'ekf_failsafe_delay',
                     'takeoff_acceptance', 'boot_time'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be finite and >= 0, got {value}')
        if not math.isfinite(self.home_amsl):
            raise ValueError(f'home_amsl must be finite, got {self.home_amsl}')


#: How a heading is steered (``ControlTargets.yaw_mode``): kept, turned to ``yaw_goal``, turned
#: at ``yaw_rate``, turned to the direction of the velocity target (ArduPilot's default).
YAW_HOLD, YAW_FIXED, YAW_RATE, YAW_TRAVEL = 0, 1, 2, 3


class ControlTargets:
    """Controller targets of the whole team, one row per vehicle (world ENU).

    ``position``/``velocity``/``acceleration`` are the kinematic target the controller tracks
    (it integrates ``acceleration`` into ``velocity`` and ``velocity`` into ``position``);
    ``position_gain``/``velocity_gain`` are the loop gains per vehicle (0 switches a loop off);
    ``shaping`` moves the velocity target to ``velocity_goal`` at the brake deceleration
    instead (a velocity setpoint, or a brake to rest); ``ceiling`` stops a climbing
    position target (takeoff height, inf when none); ``motors`` and ``grounded`` go to
    :meth:`flight_sim.dynamics.TeamDynamics.step`. ``heading`` is the vehicles' yaw (ENU, rad,
    from east counter-clockwise), advanced by :func:`steer`; ``yaw_mode`` says how (``YAW_*``)
    with ``yaw_goal`` (rad) and ``yaw_rate`` (rad/s, counter-clockwise).

    Parameters
    ----------
    n : int
        Number of vehicles (rows).
    """

    def __init__(self, n):
        self.position = np.zeros((n, 3))
        self.velocity = np.zeros((n, 3))
        self.acceleration = np.zeros((n, 3))
        self.position_gain = np.zeros(n)
        self.velocity_gain = np.zeros(n)
        self.shaping = np.zeros(n, dtype=bool)
        self.velocity_goal = np.zeros((n, 3))
        self.ceiling = np.full(n, np.inf)
        self.motors = np.zeros(n, dtype=bool)
        self.grounded = np.ones(n, dtype=bool)
        self.heading = np.zeros(n)
        self.yaw_mode = np.full(n, YAW_HOLD)
        self.yaw_goal = np.zeros(n)
        self.yaw_rate = np.zeros(n)

    def __len__(self):
        return len(self.position_gain)


def control(targets, position, velocity, dt, config):
    """Advance the targets by ``dt`` and return the commanded accelerations.

    ``a = a_t + k_v (v_t - v) + k_p clip(p_t - p)``, with the feed-forward ``a_t`` dropped on
    an axis whose velocity target hit its limit (while shaping, ``a_t`` is the ramp of the
    velocity target).

    Parameters
    ----------
    targets : ControlTargets
        Updated in place.
    position, velocity : numpy.ndarray, shape (n, 3)
        Current states, world ENU.
    dt : float
        s.
    config : AutopilotConfig
        Velocity limits, brake deceleration, position error limit.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        Commanded kinematic accelerations, m/s^2.
    """
    feed = targets.acceleration.copy()
    shaping = targets.shaping
    if shaping.any():
        change = targets.velocity_goal[shaping] - targets.velocity[shaping]
        size = np.linalg.norm(change, axis=1)
        step = np.minimum(config.brake_accel * dt, size)
        direction = change / np.maximum(size, 1e-9)[:, None]
        targets.velocity[shaping] += direction * step[:, None]
        feed[shaping] = direction * (step / dt)[:, None]
    free = ~shaping
    if free.all():
        targets.velocity += targets.acceleration * dt
    else:
        targets.velocity[free] += targets.acceleration[free] * dt
    horizontal = np.hypot(targets.velocity[:, 0], targets.velocity[:, 1])
    over = horizontal > config.max_speed
    if over.any():
        targets.velocity[over, :2] *= (config.max_speed / horizontal[over])[:, None]
        feed[over, :2] = 0.0
    over = np.abs(targets.velocity[:, 2]) > config.max_climb
    if over.any():
        targets.velocity[over, 2] = np.clip(targets.velocity[over, 2], -config.max_climb,
                                            config.max_climb)
        feed[over, 2] = 0.0
    climbing = np.isfinite(targets.ceiling)
    if climbing.any():
        # slow the climb target down before the ceiling, so the vehicle arrives without
        # overshoot (like ArduPilot's takeoff)
        room = np.maximum(targets.ceiling[climbing] - targets.position[climbing, 2], 0.0)
        before = targets.velocity[climbing, 2]
        after = np.minimum(before, np.sqrt(config.brake_accel * room))
        targets.velocity[climbing, 2] = after
        feed[climbing, 2] += (after - before) / dt
    targets.position += targets.velocity * dt
    capped = targets.position[:, 2] >= targets.ceiling
    if capped.any():
        targets.position[capped, 2] = targets.ceiling[capped]
        targets.velocity[capped, 2] = np.minimum(targets.velocity[capped, 2], 0.0)
        feed[capped, 2] = np.minimum(feed[capped, 2], 0.0)
    error = targets.position - position
    norm = np.linalg.norm(error, axis=1)
    too_far = norm > config.max_position_error
    if too_far.any():
        error[too_far] *= (config.max_position_error / norm[too_far])[:, None]
    return (feed + targets.velocity_gain[:, None] * (targets.velocity - velocity)
            + targets.position_gain[:, None] * error)


def steer(targets, dt, config):
    """Turn every heading by ``dt`` per its ``yaw_mode``, at most ``config.max_yaw_rate``.

    Parameters
    ----------
    targets : ControlTargets
        ``heading`` is updated in place (wrapped to ``[-pi, pi)``); a grounded vehicle or one
        without motors does not turn.
    dt : float
        s.
    config : AutopilotConfig
        ``max_yaw_rate`` (rad/s) and ``yaw_travel_speed`` (m/s).
    """
    mode = targets.yaw_mode
    heading = targets.heading
    limit = config.max_yaw_rate * dt
    turn = np.zeros(len(heading))
    fixed = mode == YAW_FIXED
    turn[fixed] = wrap_angle(targets.yaw_goal[fixed] - heading[fixed])
    travel = mode == YAW_TRAVEL
    if travel.any():
        vx, vy = targets.velocity[travel, 0], targets.velocity[travel, 1]
        moving = np.hypot(vx, vy) > config.yaw_travel_speed
        turn[travel] = np.where(moving, wrap_angle(np.arctan2(vy, vx) - heading[travel]), 0.0)
    rate = mode == YAW_RATE
    turn[rate] = targets.yaw_rate[rate] * dt
    turn[targets.grounded | ~targets.motors] = 0.0
    targets.heading[:] = wrap_angle(heading + np.clip(turn, -limit, limit))


@dataclass
class Echo:
    """The last target a vehicle accepted, as ``POSITION_TARGET_LOCAL_NED`` reports it.

    Attributes
    ----------
    frame : int
        ``MAV_FRAME`` of the target.
    type_mask : int
        ``POSITION_TARGET_TYPEMASK`` bits of the target.
    position : tuple of 3 floats
        Target position, m, local NED.
    velocity : tuple of 3 floats
        Target velocity, m/s, local NED.
    acceleration : tuple of 3 floats
        Target acceleration, m/s^2, local NED.
    yaw : float
        Target yaw, rad (NED: from north, clockwise).
    yaw_rate : float
        Target yaw rate, rad/s.
    """

    frame: int
    type_mask: int
    position: tuple
    velocity: tuple
    acceleration: tuple
    yaw: float
    yaw_rate: float


class Autopilot:
    """The discrete logic of one simulated flight controller.

    Parameters
    ----------
    config : AutopilotConfig
    targets : ControlTargets
        The team's targets; this autopilot owns row ``index``.
    index : int
    home : array_like, shape (3,)
        Where the vehicle stands, m, world ENU (its z is the floor).
    yaw : float
        Initial heading, rad, ENU (from east, counter-clockwise).
    now : float
        Start time, s.
    external_nav : bool
        The vehicle has no position of its own (indoors, no GPS): it needs external positions
        (and, on ArduPilot, the EKF origin) from the ground station.
    """

    def __init__(self, config, targets, index, home, yaw=0.0, now=0.0, external_nav=False):
        self.config = config
        self.kind = mav.autopilot_id(config.autopilot)
        self.targets = targets
        self.index = index
        self.home = np.asarray(home, dtype=float).copy()
        self.home_yaw = float(wrap_angle(yaw))
        self.yaw = self.home_yaw
        self.start = float(now)
        self.external_nav = bool(external_nav)
        if self.kind == mav.AUTOPILOT_ARDUPILOT:
            self.params = ParameterTable(ardupilot_params(config.guid_timeout, external_nav))
        else:
            self.params = ParameterTable(px4_params(config.offboard_loss_timeout,
                                                    config.takeoff_altitude, external_nav))
        self.armed = False
        self.mode = 'STABILIZE' if self.kind == mav.AUTOPILOT_ARDUPILOT else 'LOITER'
        self.intended_mode = self.mode     # PX4: the mode last asked for comes back on disarm
        self.landed_state = ON_GROUND
        self.control = 'idle'        # idle, hold, takeoff, land, setpoint, rtl
        self.last_setpoint = -math.inf
        self.setpoint_position = False
        self.armed_since = None
        self.touchdown_since = None
        self.echo = None
        self._setpoint_mode = mav.setpoint_mode(self.kind)
        self._yaw_asked = math.nan   # the last yaw target (NED) and its ENU heading
        self._yaw_goal = 0.0
        self.messages = []           # (severity, text) STATUSTEXT waiting to be sent
        # estimator: external positions and the EKF origin
        self.ext_nav_last = None     # time of the last accepted sample, s
        self.ext_nav_usec = None     # its time_usec
        self.ext_nav_velocity = False
        self.position_lost_since = None
        self.origin = None           # (lat degE7, lon degE7, alt mm AMSL)
        self.origin_changed = False  # a new origin to announce (GPS_GLOBAL_ORIGIN)
        self.counts = {'ext_nav': 0, 'ext_nav_dropped': 0, 'origin_lost': 0}
        # failsafes
        self.gcs_last = None         # last heartbeat of the ground station, s
        self.gcs_failsafe = False
        self.ekf_failsafe = False
        self.prearm_shown = -math.inf
        self.battery = Battery(config.battery)
        self._last_update = float(now)
        self._booted = not (self.kind == mav.AUTOPILOT_ARDUPILOT and config.boot_time > 0.0)
        self._grounded()

    @property
    def yaw(self):
        """Current heading, rad, ENU (the row of ``targets.heading``)."""
        return float(self.targets.heading[self.index])

    @yaw.setter
    def yaw(self, value):
        self.targets.heading[self.index] = float(wrap_angle(value))

    def _keep_heading(self):
        self.targets.yaw_mode[self.index] = YAW_HOLD

    # --- facts the vehicle reports ----------------------------------------------------------
    @property
    def setpoint_mode(self):
        """The mode that takes external setpoints, for this autopilot."""
        return mav.setpoint_mode(self.kind)

    @property
    def guid_timeout(self):
        """ArduPilot ``GUID_TIMEOUT`` as acted on (values below 0.1 s act as 0.1 s)."""
        return max(self.params.get('GUID_TIMEOUT', self.config.guid_timeout), 0.1)

    @property
    def offboard_loss_timeout(self):
        """PX4 ``COM_OF_LOSS_T``, s."""
        return self.params.get('COM_OF_LOSS_T', self.config.offboard_loss_timeout)

    def _warm(self, now):
        return now - self.start >= self.config.ready_delay

    def position_ok(self, now):
        """The EKF has a position: its own source ``ready_delay`` after start, or external
        positions that are not older than the outage timeout.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        if not self.external_nav:
            return self._warm(now)
        return self.ext_nav_last is not None and self.position_lost_since is None

    def local_position_valid(self, now):
        """LOCAL_POSITION_NED is sent: always with an own source, once external positions were
        fused for an indoor vehicle (then also through an outage, dead-reckoned).

        Parameters
        ----------
        now : float
            Simulation time, s (unused: the answer depends on what was fused).
        """
        return not self.external_nav or self.ext_nav_last is not None

    def ready(self, now):
        """The EKF is ready for a takeoff: a position, and (ArduPilot indoors) an origin.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        if not (self._warm(now) and self.position_ok(now)):
            return False
        return not (self.external_nav and self.kind == mav.AUTOPILOT_ARDUPILOT
                    and self.origin is None)

    def prearm_failure(self, now):
        """The first failing pre-arm check as the autopilot words it, or None when passing.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        if self.kind == mav.AUTOPILOT_PX4:
            if self.mode == 'OFFBOARD' and not self.armed:
                return 'Preflight Fail: Offboard mode needs a hold mode to arm'
            if not (self._warm(now) and self.position_ok(now)):
                return 'Preflight Fail: No valid position estimate'
            return None
        if not self._warm(now):
            return 'PreArm: Gyros inconsistent'
        if not self.position_ok(now):
            return 'PreArm: Need Position Estimate'
        if self.external_nav and self.origin is None:
            return 'PreArm: AHRS: waiting for home'
        return None

    def prearm_checks_enabled(self):
        """ArduPilot ``ARMING_CHECK`` 0 turns the checks (and the SYS_STATUS bit) off."""
        return self.kind == mav.AUTOPILOT_PX4 or self.params.get('ARMING_CHECK', 1) != 0

    def prearm_passing(self, now):
        """The SYS_STATUS prearm bit: healthy when armed or the checks pass.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        return self.armed or self.prearm_failure(now) is None

    def ekf_flags(self, now):
        """``EKF_STATUS_REPORT.flags``.

        Own source: constant-position mode (0x80) before ``ready_delay``, position flags after.
        Indoors (as observed on SITL): 0x00a7 before the first external position (0x08 and
        0x10 set already), 0x033f while fused, 0x0025 after an outage.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        base = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT
                | mavlink.EKF_POS_VERT_ABS)
        fused = base | mav.EKF_REQUIRED | mavlink.EKF_PRED_POS_HORIZ_REL \
            | mavlink.EKF_PRED_POS_HORIZ_ABS
        if self.external_nav:
            if self.ext_nav_last is None:
                return base | mav.EKF_REQUIRED | mav.EKF_FORBIDDEN
            if self.position_lost_since is not None:
                return mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_VERT \
                    | mavlink.EKF_POS_VERT_ABS
            return fused
        return fused if self._warm(now) else base | mav.EKF_FORBIDDEN

    def gps_fix(self, now):
        """``GPS_RAW_INT.fix_type``: 0 without a GPS (indoors), else 3D once ready.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        if self.external_nav:
            return mavlink.GPS_FIX_TYPE_NO_GPS
        return mav.GPS_FIX_REQUIRED if self._warm(now) else mavlink.GPS_FIX_TYPE_NO_FIX

    def home_known(self, now):
        """HOME_POSITION is sent: indoors on ArduPilot once the origin is set, else once the
        EKF has a position.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        if self.external_nav and self.kind == mav.AUTOPILOT_ARDUPILOT:
            return self.origin is not None
        return self._warm(now) and self.position_ok(now)

    def base_mode(self):
        """HEARTBEAT ``base_mode`` and ``custom_mode``."""
        flags, custom = mav.mode_encoding(self.kind, self.mode)
        if self.armed:
            flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return flags, custom

    @property
    def in_setpoint_control(self):
        """True while the vehicle flies the external setpoints (its controller is in setpoint
        control).
        """
        return self.control == 'setpoint'

    # --- target helpers -----------------------------------------------------------------
    def _gains(self, position=True, velocity=True):
        t, i = self.targets, self.index
        t.position_gain[i] = self.config.position_gain if position else 0.0
        t.velocity_gain[i] = self.config.velocity_gain if velocity else 0.0

    def _grounded(self):
        t, i = self.targets, self.index
        t.grounded[i] = True
        t.motors[i] = self.armed
        t.shaping[i] = False
        t.ceiling[i] = np.inf
        t.acceleration[i] = 0.0
        t.velocity[i] = 0.0
        self._gains(False, False)
        self._keep_heading()
        self.control = 'idle'

    def _hold(self, position, velocity):
        """Brake from the current state to rest and hold there."""
        t, i = self.targets, self.index
        t.position[i] = position
        t.velocity[i] = velocity
        t.acceleration[i] = 0.0
        t.shaping[i] = True
        t.velocity_goal[i] = 0.0
        t.ceiling[i] = np.inf
        t.grounded[i] = False
        t.motors[i] = True
        self._gains()
        self._keep_heading()
        self.control = 'hold'

    def _say(self, text, severity=mavlink.MAV_SEVERITY_INFO):
        self.messages.append((severity, text))

    # --- commands ---------------------------------------------------------------------------
    def command(self, command, params, now, position, velocity):
        """Answer one ``COMMAND_LONG``/``COMMAND_INT``; returns a ``MAV_RESULT``.

        Parameters
        ----------
        command : int
            ``MAV_CMD``.
        params : sequence of 7 floats
        now : float
            s.
        position, velocity : numpy.ndarray, shape (3,)
            The vehicle's state, world ENU.
        """
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if params[0] >= 0.5:
                return self.arm(now)
            return self.disarm(force=params[1] == FORCE_DISARM, now=now)
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            name = mav.mode_from_set_mode(self.kind, params[0], params[1], params[2])
            return self.set_mode(name, now, position, velocity)
        if command == mavlink.MAV_CMD_NAV_TAKEOFF:
            return self.takeoff(params[6], now, position)
        if command == mavlink.MAV_CMD_NAV_LAND:
            return self.land(now, position, velocity)
        if command == mavlink.MAV_CMD_RUN_PREARM_CHECKS:
            return self.run_prearm_checks(now)
        return UNSUPPORTED

    def run_prearm_checks(self, now):
        """``MAV_CMD_RUN_PREARM_CHECKS``: report the failing check (ArduPilot's PreArm text).

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        if self.armed:
            return TEMPORARILY_REJECTED
        failure = self.prearm_failure(now) if self.prearm_checks_enabled() else None
        if failure is not None:
            self._say(failure, mavlink.MAV_SEVERITY_CRITICAL)
            self.prearm_shown = now
        return ACCEPTED

    def arm(self, now):
        """Arm the motors (``MAV_CMD_COMPONENT_ARM_DISARM`` with param1 = 1); returns a
        ``MAV_RESULT``.

        Refused (``FAILED``) in a mode that cannot arm; PX4 (``DENIED``) and an indoor
        ArduPilot with its checks on (``FAILED``) refuse while a pre-arm check fails, with
        the autopilot's STATUSTEXT.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        if self.armed:
            return ACCEPTED
        if self.mode in _NO_ARMING:
            self._say(f'Arm: mode {self.mode} not armable', mavlink.MAV_SEVERITY_CRITICAL)
            return FAILED
        if self.kind == mav.AUTOPILOT_PX4:
            failure = self.prearm_failure(now)
            if failure is not None:
                self._say(f'Arming denied: {failure.partition(": ")[2]}',
                          mavlink.MAV_SEVERITY_CRITICAL)
                return DENIED
        elif self.external_nav and self.prearm_checks_enabled():
            # indoors the arming checks refuse what the pre-arm checks report (with GPS,
            # arming can succeed before the EKF is ready for a takeoff: MAVLINK_NOTES)
            failure = self.prearm_failure(now)
            if failure is not None:
                self._say(f'Arm: {failure.partition(": ")[2]}', mavlink.MAV_SEVERITY_CRITICAL)
                return FAILED
        self.armed = True
        self.armed_since = now
        self.targets.motors[self.index] = True
        return ACCEPTED

    def disarm(self, force=False, now=None):
        """Disarm the motors; returns a ``MAV_RESULT``.

        In flight only when forced (then the motors stop and it falls). PX4 returns to the
        mode asked for last.

        Parameters
        ----------
        force : bool, optional
            Disarm even in flight (param2 = 21196).
        now : float, optional
            Simulation time, s (unused).
        """
        if not self.armed:
            return ACCEPTED
        if self.landed_state != ON_GROUND and not force:
            self._say('Disarm: vehicle is flying', mavlink.MAV_SEVERITY_CRITICAL)
            return FAILED
        self.armed = False
        self.armed_since = None
        self.targets.motors[self.index] = False
        if self.kind == mav.AUTOPILOT_PX4 and self.intended_mode != self.mode:
            self.mode = self.intended_mode      # PX4: the mode asked for last comes back
        if self.landed_state == ON_GROUND:
            self._grounded()
        else:
            self.control = 'idle'
        return ACCEPTED

    def set_mode(self, name, now, position, velocity):
        """Switch to the flight mode ``name``; returns a ``MAV_RESULT``.

        ``FAILED`` for a mode this autopilot does not have, ``DENIED`` for PX4's TAKEOFF
        and for OFFBOARD without a recent setpoint stream.

        Parameters
        ----------
        name : str or None
            Mode name (None: a request that decoded to no mode).
        now : float
            Simulation time, s.
        position, velocity : numpy.ndarray, shape (3,)
            The vehicle's state, m and m/s, world ENU (where a hold or a landing
            starts).
        """
        modes = ARDUPILOT_MODES if self.kind == mav.AUTOPILOT_ARDUPILOT else PX4_MODES
        if name is None or name not in modes:
            self._say(f'Mode change failed: {name or "unknown mode"} not available',
                      mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        if name == self.mode:
            self.intended_mode = name
            return ACCEPTED
        if name == 'TAKEOFF':
            return DENIED
        if name == 'OFFBOARD' and now - self.last_setpoint > self.offboard_loss_timeout:
            self._say('Switching to Offboard is currently not available',
                      mavlink.MAV_SEVERITY_CRITICAL)
            return DENIED
        self._enter(name, position, velocity)
        self.intended_mode = name
        return ACCEPTED

    def _enter(self, name, position, velocity):
        """Switch to mode ``name`` (already checked) and start what it does."""
        self.mode = name
        if name == 'LAND':
            self._start_landing(position, velocity)
        elif self.landed_state in (IN_AIR, TAKEOFF):
            if self.landed_state == TAKEOFF:
                self.landed_state = IN_AIR
            self._hold(position, velocity)
            if name == 'RTL':
                self.control = 'rtl'

    def takeoff(self, altitude, now, position):
        """Take off (``MAV_CMD_NAV_TAKEOFF``); returns a ``MAV_RESULT``.

        Refused (``FAILED``, with a STATUSTEXT) unless armed, on the ground, with the EKF
        ready and, on ArduPilot, in GUIDED; then it climbs at the takeoff speed to the
        height.

        Parameters
        ----------
        altitude : float
            The command's param7. ArduPilot: height above home, m; PX4: altitude, m
            AMSL (NaN: ``MIS_TAKEOFF_ALT`` above home).
        now : float
            Simulation time, s.
        position : numpy.ndarray, shape (3,)
            The vehicle's position, m, world ENU.
        """
        if self.kind == mav.AUTOPILOT_PX4:
            height = (self.params.get('MIS_TAKEOFF_ALT', self.config.takeoff_altitude)
                      if not math.isfinite(altitude) else altitude - self.config.home_amsl)
        else:
            height = altitude
            if self.mode != 'GUIDED':
                self._say(f'Takeoff: mode {self.mode} does not take off',
                          mavlink.MAV_SEVERITY_WARNING)
                return FAILED
        if not self.armed:
            self._say('Takeoff: not armed', mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        if self.landed_state != ON_GROUND:
            self._say('Takeoff: already flying', mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        if not self.ready(now):
            self._say('Takeoff: EKF has no position estimate', mavlink.MAV_SEVERITY_CRITICAL)
            return FAILED
        if not math.isfinite(height) or height <= 0.0:
            self._say(f'Takeoff: bad altitude {height:.2f} m', mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        t, i = self.targets, self.index
        t.position[i] = position
        t.velocity[i] = 0.0
        t.acceleration[i] = 0.0
        t.shaping[i] = True             # ramp up to the climb rate, slow down at the top
        t.velocity_goal[i] = (0.0, 0.0, self.config.takeoff_speed)
        t.ceiling[i] = self.home[2] + height
        t.grounded[i] = False
        t.motors[i] = True
        self._gains()
        self._keep_heading()
        self.control = 'takeoff'
        self.landed_state = TAKEOFF
        if self.kind == mav.AUTOPILOT_PX4:
            self.mode = 'TAKEOFF'
        return ACCEPTED

    def land(self, now, position, velocity):
        """Land where it is (``MAV_CMD_NAV_LAND``: mode LAND); returns ``ACCEPTED``.

        Parameters
        ----------
        now : float
            Simulation time, s (unused).
        position, velocity : numpy.ndarray, shape (3,)
            The vehicle's state, m and m/s, world ENU, from which the descent starts.
        """
        if self.mode != 'LAND':
            self.mode = 'LAND'
            self._start_landing(position, velocity)
        return ACCEPTED

    def _start_landing(self, position, velocity):
        if self.landed_state == ON_GROUND:
            return
        t, i = self.targets, self.index
        t.position[i] = position
        t.velocity[i] = velocity
        t.acceleration[i] = 0.0
        t.shaping[i] = True             # from the current velocity to the descent rate
        t.velocity_goal[i] = (0.0, 0.0, -self.config.land_speed)
        t.ceiling[i] = np.inf
        t.grounded[i] = False
        self._gains()
        self._keep_heading()
        self.control = 'land'
        self.landed_state = LANDING
        self.touchdown_since = None

    # --- setpoints ----------------------------------------------------------------------
    def setpoint(self, msg, now, position, velocity):
        """Read one ``SET_POSITION_TARGET_LOCAL_NED`` (already addressed to this vehicle).

        Parameters
        ----------
        msg : pymavlink message
            The ``SET_POSITION_TARGET_LOCAL_NED`` (local NED).
        now : float
            Simulation time, s.
        position, velocity : numpy.ndarray, shape (3,)
            The vehicle's state, m and m/s, world ENU.

        Returns
        -------
        bool
            True when the vehicle acts on it (then it is echoed).
        """
        groups = _target_groups(int(msg.type_mask))
        px4 = self.kind == mav.AUTOPILOT_PX4
        if px4:
            self.last_setpoint = now          # the offboard signal, whatever the mode
        if self.mode != self._setpoint_mode or self.landed_state not in (
                _PX4_FLYING if px4 else _ARDUPILOT_FLYING):
            return False
        frame = msg.coordinate_frame
        if frame not in _FRAMES:
            return False
        use_position, use_velocity, use_acceleration = \
            groups.position, groups.velocity, groups.acceleration
        if not (use_position or use_velocity or use_acceleration):
            return False
        ned_position = (msg.x, msg.y, msg.z)
        ned_velocity = (msg.vx, msg.vy, msg.vz)
        ned_acceleration = (msg.afx, msg.afy, msg.afz)
        finite = math.isfinite
        for use, vector in ((use_position, ned_position), (use_velocity, ned_velocity),
                            (use_acceleration, ned_acceleration)):
            if use and not (finite(vector[0]) and finite(vector[1]) and finite(vector[2])):
                return False
        if not px4 and (groups.force or (use_position and use_acceleration)):
            self._say('Guided: target refused, holding', mavlink.MAV_SEVERITY_WARNING)
            self._hold(position, velocity)
            return False
        if self.landed_state == TAKEOFF:
            # ModeGuided: a target replaces the takeoff submode (the climb stops being the
            # autopilot's), and the vehicle is no longer "taking off"
            self.landed_state = IN_AIR
        self.last_setpoint = now
        self.setpoint_position = use_position
        rotate = frame in _BODY_FRAMES
        t, i = self.targets, self.index
        if self.control != 'setpoint':
            t.position[i] = position
            t.velocity[i] = velocity
        t.shaping[i] = False
        t.ceiling[i] = np.inf
        if use_position:
            offset = frame != mavlink.MAV_FRAME_LOCAL_NED
            t.position[i] = self._enu(ned_position, rotate) + (position if offset else 0.0)
            t.velocity[i] = self._enu(ned_velocity, rotate) if use_velocity else 0.0
        elif use_velocity and not use_acceleration:
            t.shaping[i] = True                 # ramp to the velocity, then hold it
            t.velocity_goal[i] = self._enu(ned_velocity, rotate)
        elif use_velocity:
            t.velocity[i] = self._enu(ned_velocity, rotate)
        t.acceleration[i] = self._enu(ned_acceleration, rotate) if use_acceleration else 0.0
        if px4 and not use_position:
            # PX4 feeds an acceleration-only target forward without feedback; velocity
            # targets get the velocity loop only
            self._gains(position=False, velocity=use_velocity)
        else:
            self._gains()
        self._steer_heading(groups, msg)
        self.control = 'setpoint'
        self.echo = Echo(frame, int(msg.type_mask), ned_position, ned_velocity,
                         ned_acceleration, float(msg.yaw), float(msg.yaw_rate))
        return True

    def _steer_heading(self, groups, msg):
        t, i = self.targets, self.index
        if groups.yaw and math.isfinite(msg.yaw):
            t.yaw_mode[i] = YAW_FIXED
            if msg.yaw != self._yaw_asked:      # a stream holds its yaw: convert it once
                self._yaw_asked = msg.yaw
                self._yaw_goal = ned_euler_to_enu(0.0, 0.0, msg.yaw)[2]
            t.yaw_goal[i] = self._yaw_goal
        elif groups.yaw_rate and math.isfinite(msg.yaw_rate):
            t.yaw_mode[i] = YAW_RATE
            t.yaw_rate[i] = -msg.yaw_rate              # NED: clockwise; ENU: counter-clockwise
        elif self.kind == mav.AUTOPILOT_ARDUPILOT:
            t.yaw_mode[i] = YAW_TRAVEL                  # WP_YAW_BEHAVIOR 2 (the default)
        else:
            t.yaw_mode[i] = YAW_HOLD                    # PX4 keeps its heading

    def _enu(self, ned, rotate):
        """A target vector (3 floats, local NED; body NED when ``rotate``) in world ENU."""
        if rotate:      # body NED: x forward along the heading, y right
            heading = yaw_ned_to_enu(self.yaw)
            c, s = math.cos(heading), math.sin(heading)
            ned = (c * ned[0] - s * ned[1], s * ned[0] + c * ned[1], ned[2])
        return ned_to_enu(ned)

    # --- the estimator's inputs and the ground station's heartbeat -------------------------
    def external_position(self, now, usec, with_velocity=False):
        """One VISION_POSITION_ESTIMATE or ODOMETRY sample (finite, in an accepted frame).

        Parameters
        ----------
        now : float
            s.
        usec : int
            The sample's ``time_usec``.
        with_velocity : bool
            The sample carries a velocity (ODOMETRY).

        Returns
        -------
        bool
            True when the EKF takes it.
        """
        if not self.external_nav or now - self.start < self.config.ekf_start_time:
            self.counts['ext_nav_dropped'] += 1
            return False
        usec = int(usec)
        if self.kind == mav.AUTOPILOT_ARDUPILOT and self.ext_nav_usec is not None and \
                0 <= usec - self.ext_nav_usec < mav.EXTERNAL_NAV_MIN_INTERVAL * 1e6:
            self.counts['ext_nav_dropped'] += 1         # EKF3: closer than 20 ms
            return False
        first = self.ext_nav_last is None
        recovered = self.position_lost_since is not None
        self.ext_nav_last = now
        self.ext_nav_usec = usec
        self.ext_nav_velocity = bool(with_velocity)
        self.position_lost_since = None
        self.counts['ext_nav'] += 1
        if first and self.kind == mav.AUTOPILOT_ARDUPILOT:
            self._say('EKF3 IMU0 is using external nav data')
        if recovered:
            self._say('EKF position recovered' if self.kind == mav.AUTOPILOT_PX4 else
                      'EKF3 IMU0 is using external nav data')
        return True

    def set_origin(self, now, latitude, longitude, altitude):
        """``SET_GPS_GLOBAL_ORIGIN`` (degE7, degE7, mm AMSL): no ACK; lost while the EKF
        starts, ignored once an origin exists (ArduPilot cannot move it).

        Parameters
        ----------
        now : float
            Simulation time, s.
        latitude, longitude : int
            Origin, degE7.
        altitude : int
            Origin altitude, mm AMSL.

        Returns
        -------
        bool
            True when it became the origin.
        """
        if now - self.start < self.config.ekf_start_time:
            self.counts['origin_lost'] += 1
            return False
        if self.origin is not None:
            return False
        if not (-90e7 <= latitude <= 90e7 and -180e7 <= longitude <= 180e7) or \
                (latitude == 0 and longitude == 0):
            return False                # check_latlng: silently dropped
        self.origin = (int(latitude), int(longitude), int(altitude))
        self.origin_changed = True
        return True

    def gcs_heartbeat(self, now, sysid):
        """A HEARTBEAT of a ground station (type GCS) with system id ``sysid``.

        Parameters
        ----------
        now : float
            Arrival time, s.
        sysid : int
            MAVLink system id of the ground station (ArduPilot counts only
            ``MAV_GCS_SYSID``'s).
        """
        if self.kind == mav.AUTOPILOT_ARDUPILOT and \
                sysid != int(self.params.get('MAV_GCS_SYSID', 255)):
            return
        self.gcs_last = now

    # --- time ---------------------------------------------------------------------------
    def update(self, now, position, velocity, on_floor):
        """Advance the discrete logic after a dynamics step.

        Parameters
        ----------
        now : float
            s.
        position, velocity : numpy.ndarray, shape (3,)
            State after the step, world ENU.
        on_floor : bool
            The vehicle touches the floor.
        """
        config = self.config
        self.battery.drain(now - self._last_update, bool(self.targets.motors[self.index]))
        self._last_update = now
        self._estimator(now)
        if not self._booted and now - self.start >= config.boot_time:
            self._booted = True
            self._say('ArduPilot Ready')
            if not self.armed and self.mode != 'STABILIZE':
                self.mode = self.intended_mode = 'STABILIZE'     # the mode set before is lost
        if not self.armed and self.landed_state != ON_GROUND and on_floor:
            self.landed_state = ON_GROUND      # fell after a forced disarm
            self._grounded()
            return
        if self.armed and self.landed_state == ON_GROUND and self.control == 'idle' \
                and config.disarm_delay > 0.0 and now - self.armed_since >= config.disarm_delay:
            self._say('Disarming motors: no takeoff', mavlink.MAV_SEVERITY_INFO)
            self.disarm(now=now)
        elif self.control == 'takeoff':
            self._takeoff_progress(position, velocity)
        elif self.control == 'setpoint':
            if self.kind == mav.AUTOPILOT_ARDUPILOT and not self.setpoint_position \
                    and now - self.last_setpoint > self.guid_timeout:
                self._say('Guided: setpoint timeout, braking', mavlink.MAV_SEVERITY_WARNING)
                self._hold(position, velocity)
        elif self.control == 'rtl':
            self._return_home(position, velocity)
        if self.kind == mav.AUTOPILOT_PX4 and self.mode == 'OFFBOARD' and self.armed \
                and now - self.last_setpoint > self.offboard_loss_timeout:
            action = int(self.params.get('COM_OBL_RC_ACT', 0))
            if action in (0, 1, 2):           # RC modes: without RC, the RC-loss action
                action = LINK_ACTIONS.get(int(self.params.get('NAV_RCL_ACT', 2)), 'rtl')
            else:
                action = OBL_ACTIONS.get(action, 'rtl')
            self._failsafe('Failsafe: offboard signal lost', action, now, position, velocity)
        self._link_failsafe(now, position, velocity)
        self._ekf_failsafe(now, position, velocity)
        if self.control == 'land':
            if on_floor:
                if self.touchdown_since is None:
                    self.touchdown_since = now
                elif now - self.touchdown_since >= 0.5:
                    self.landed_state = ON_GROUND
                    self._grounded()
                    self.touchdown_since = now
                    self.armed_since = now
            else:
                self.touchdown_since = None
        elif self.landed_state == ON_GROUND and self.mode in ('LAND', 'RTL') and self.armed \
                and self.touchdown_since is not None \
                and now - self.touchdown_since >= config.land_disarm_delay:
            self._say('Landed: disarming', mavlink.MAV_SEVERITY_INFO)
            self.disarm(now=now)
            self.touchdown_since = None
        if self.kind == mav.AUTOPILOT_ARDUPILOT and not self.armed \
                and now - self.prearm_shown >= config.prearm_display_period \
                and self.prearm_checks_enabled():
            failure = self.prearm_failure(now)
            if failure is not None:
                self._say(failure, mavlink.MAV_SEVERITY_CRITICAL)
                self.prearm_shown = now

    def _takeoff_progress(self, position, velocity):
        t, i = self.targets, self.index
        goal = t.ceiling[i]
        if self.kind == mav.AUTOPILOT_PX4:
            # navigator: the takeoff is reached within the acceptance radius; Hold (LOITER)
            # then stops the vehicle where it is, short of the height
            if position[2] >= goal - self.config.takeoff_acceptance:
                self.landed_state = IN_AIR
                self.mode = 'LOITER'
                self._hold(position, velocity)
            return
        # ModeGuided / AC_AutoTakeoff: complete when the climb *target* is at the height and
        # its climb rate below 10 % of the maximum; the vehicle still lags below it
        if t.position[i, 2] >= goal - 1e-3 and t.velocity[i, 2] < 0.1 * self.config.takeoff_speed:
            self.landed_state = IN_AIR
            t.shaping[i] = True                 # hold where the climb target stopped
            t.velocity_goal[i] = 0.0
            t.ceiling[i] = np.inf
            self.control = 'hold'

    def _return_home(self, position, velocity):
        """RTL: fly to above home at the current height, then land there."""
        t, i = self.targets, self.index
        offset = self.home[:2] - position[:2]
        distance = float(np.hypot(*offset))
        if distance < 0.2 and np.hypot(*velocity[:2]) < 0.2:
            self._start_landing(position, velocity)
            return
        speed = min(self.config.rtl_speed, distance)
        t.shaping[i] = True
        t.velocity_goal[i] = (offset[0] / max(distance, 1e-9) * speed,
                              offset[1] / max(distance, 1e-9) * speed, 0.0)

    def _failsafe(self, why, action, now, position, velocity):
        """Do a failsafe ``action``: 'hold', 'brake', 'land', 'rtl', 'disarm' or 'althold'."""
        flying = self.landed_state != ON_GROUND
        if not flying and self.kind == mav.AUTOPILOT_ARDUPILOT:
            self._say(f'{why}: disarming', mavlink.MAV_SEVERITY_CRITICAL)
            self.disarm(now=now)
            return
        mode = {'hold': 'LOITER', 'brake': 'BRAKE', 'land': 'LAND', 'rtl': 'RTL',
                'althold': 'ALT_HOLD'}.get(action)
        if action == 'disarm':
            self._say(f'{why}: disarming', mavlink.MAV_SEVERITY_CRITICAL)
            self.disarm(force=True, now=now)
            return
        if self.kind == mav.AUTOPILOT_PX4 and mode == 'BRAKE':
            mode = 'LOITER'
        self._say(f'{why}: changed to {mode} mode', mavlink.MAV_SEVERITY_CRITICAL)
        if mode != self.mode:
            self._enter(mode, position, velocity)

    def _link_failsafe(self, now, position, velocity):
        """Ground-station loss: ArduPilot FS_GCS_*, PX4 NAV_DLL_ACT / COM_DL_LOSS_T."""
        if self.gcs_last is None:
            return                          # never triggers before the first heartbeat
        if self.kind == mav.AUTOPILOT_ARDUPILOT:
            enabled = int(self.params.get('FS_GCS_ENABLE', 0))
            timeout = self.params.get('FS_GCS_TIMEOUT', 5.0)
            action = FS_GCS_ACTIONS.get(enabled, 'rtl')
        else:
            enabled = int(self.params.get('NAV_DLL_ACT', 0))
            timeout = self.params.get('COM_DL_LOSS_T', 10.0)
            action = LINK_ACTIONS.get(enabled, 'rtl')
        lost = now - self.gcs_last > timeout
        if enabled and lost and not self.gcs_failsafe:
            self.gcs_failsafe = True
            if not self.armed:
                self._say('GCS Failsafe', mavlink.MAV_SEVERITY_CRITICAL)
            elif self.mode == 'LAND':
                self._say('GCS Failsafe: continuing landing', mavlink.MAV_SEVERITY_CRITICAL)
            else:
                self._failsafe('GCS Failsafe', action, now, position, velocity)
        elif self.gcs_failsafe and not lost:
            self.gcs_failsafe = False
            self._say('GCS Failsafe Cleared', mavlink.MAV_SEVERITY_CRITICAL)

    def _estimator(self, now):
        if not self.external_nav or self.ext_nav_last is None:
            return
        timeout = (self.config.ext_nav_velocity_timeout if self.ext_nav_velocity
                   else self.config.ext_nav_timeout)
        if self.position_lost_since is None and now - self.ext_nav_last > timeout:
            self.position_lost_since = now
            self._say('EKF3 lane switch: no external nav data' if self.kind ==
                      mav.AUTOPILOT_ARDUPILOT else 'Estimator: no position aiding',
                      mavlink.MAV_SEVERITY_WARNING)

    def _ekf_failsafe(self, now, position, velocity):
        """No position for ``ekf_failsafe_delay``, armed in the air: land (the mode stays LAND
        after the position is back)."""
        lost = self.position_lost_since is not None
        if not lost:
            if self.ekf_failsafe:
                self.ekf_failsafe = False
                self._say('EKF Failsafe Cleared', mavlink.MAV_SEVERITY_CRITICAL)
            return
        if self.ekf_failsafe or not self.armed or self.landed_state == ON_GROUND or \
                now - self.position_lost_since < self.config.ekf_failsafe_delay:
            return
        self.ekf_failsafe = True
        if self.kind == mav.AUTOPILOT_PX4:
            action = 'land'
        else:
            choice = int(self.params.get('FS_EKF_ACTION', 1))
            if choice == 0 or (choice in (1, 2) and self.mode not in _POSITION_MODES):
                self._say('EKF Failsafe', mavlink.MAV_SEVERITY_CRITICAL)
                return
            action = 'althold' if choice == 2 else 'land'
        if self.mode == 'LAND':
            return
        self._failsafe('EKF Failsafe', action, now, position, velocity)
