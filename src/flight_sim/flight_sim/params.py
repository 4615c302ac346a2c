"""The parameters a simulated autopilot answers over the MAVLink parameter protocol.

Each simulated vehicle has a :class:`ParameterTable`: a fixed set of named, typed parameters
with defaults, the ones the ground station reads and sets (failsafes) or an operator checks
(the indoor position source). The autopilot logic reads the modelled ones every step, so a
``PARAM_SET`` acts at once, as on the real autopilots. Names, types and defaults follow
ArduCopter 4.7 and PX4 main (see ``MAVLINK_NOTES.md``); the values of the position-source
parameters reflect how the vehicle is configured (``external_nav``) and are stored but not
modelled (setting them does not change the source).

No rclpy, no sockets: :mod:`flight_sim.vehicle` encodes the values on the wire
(:func:`formation_core.mavlink.encode_param`: floats on ArduPilot, integers bytewise on PX4).
"""

from dataclasses import dataclass
import math

from formation_core import mavlink as mav

REAL32 = mav.PARAM_REAL32
INT8 = mav.PARAM_INT8
INT16 = mav.mavlink.MAV_PARAM_TYPE_INT16
INT32 = mav.PARAM_INT32


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its name (at most 16 characters), ``MAV_PARAM_TYPE`` and default.

    Like the real autopilots, a PARAM_SET is checked against the type only (a documented
    range is not enforced on the wire).

    Attributes
    ----------
    name : str
        Parameter name, at most 16 characters.
    param_type : int
        ``MAV_PARAM_TYPE`` of the value.
    default : float
        Value at boot.
    """

    name: str
    param_type: int
    default: float


def ardupilot_params(guid_timeout=3.0, external_nav=False):
    """ArduCopter's parameters that the simulator models or reports.

    Modelled: ``GUID_TIMEOUT`` (s, acted on with a floor of 0.1 s), ``FS_GCS_ENABLE`` (0 off,
    1/2/3/6 RTL, 4/5 Land, 7 Brake), ``FS_GCS_TIMEOUT`` (s), ``MAV_GCS_SYSID`` (whose heartbeats
    count), ``FS_EKF_ACTION`` (1 Land when the mode needs a position, 2 AltHold, 3 Land),
    ``ARMING_CHECK`` (0: pre-arm checks off). Reported: the EKF3 source set of an indoor
    vehicle (``external_nav``) or of one with GPS.

    Parameters
    ----------
    guid_timeout : float, optional
        Default of ``GUID_TIMEOUT``, s.
    external_nav : bool, optional
        Indoor vehicle: the EKF3 sources are external navigation, not GPS.
    """
    indoor = bool(external_nav)
    return [
        ParamSpec('GUID_TIMEOUT', REAL32, guid_timeout),
        ParamSpec('FS_GCS_ENABLE', INT8, 0),
        ParamSpec('FS_GCS_TIMEOUT', REAL32, 5.0),
        ParamSpec('MAV_GCS_SYSID', INT16, 255),
        ParamSpec('FS_EKF_ACTION', INT8, 1),
        ParamSpec('ARMING_CHECK', INT32, 1),
        ParamSpec('GPS1_TYPE', INT8, 0 if indoor else 1),
        ParamSpec('VISO_TYPE', INT8, 1 if indoor else 0),
        ParamSpec('VISO_POS_M_NSE', REAL32, 0.2),
        ParamSpec('VISO_DELAY_MS', INT16, 10),
        ParamSpec('EK3_SRC1_POSXY', INT8, 6 if indoor else 3),
        ParamSpec('EK3_SRC1_VELXY', INT8, 0 if indoor else 3),
        ParamSpec('EK3_SRC1_POSZ', INT8, 1),
        ParamSpec('EK3_SRC1_VELZ', INT8, 0 if indoor else 3),
        ParamSpec('EK3_SRC1_YAW', INT8, 1),
    ]


def px4_params(offboard_loss_timeout=1.0, takeoff_altitude=2.5, external_nav=False):
    """PX4's parameters that the simulator models or reports.

    Modelled: ``COM_OF_LOSS_T`` (s), ``COM_OBL_RC_ACT`` (0 Position, 1 Altitude, 2 Stabilized:
    need RC, so ``NAV_RCL_ACT`` is done instead; 3 Return, 4 Land, 5 Hold, 6 Terminate,
    7 Disarm), ``NAV_RCL_ACT`` (1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm),
    ``NAV_DLL_ACT`` (0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm), ``COM_DL_LOSS_T``
    (s), ``MIS_TAKEOFF_ALT`` (m, the height of a takeoff without an altitude). Reported: the
    EKF2 aiding sources (external vision or GPS).

    Parameters
    ----------
    offboard_loss_timeout : float, optional
        Default of ``COM_OF_LOSS_T``, s.
    takeoff_altitude : float, optional
        Default of ``MIS_TAKEOFF_ALT``, m above home.
    external_nav : bool, optional
        Indoor vehicle: the EKF2 aids with external vision, not GPS.
    """
    indoor = bool(external_nav)
    return [
        ParamSpec('COM_OF_LOSS_T', REAL32, offboard_loss_timeout),
        ParamSpec('COM_OBL_RC_ACT', INT32, 0),
        ParamSpec('NAV_RCL_ACT', INT32, 2),
        ParamSpec('NAV_DLL_ACT', INT32, 0),
        ParamSpec('COM_DL_LOSS_T', INT32, 10),
        ParamSpec('MIS_TAKEOFF_ALT', REAL32, takeoff_altitude),
        ParamSpec('EKF2_EV_CTRL', INT32, 3 if indoor else 0),
        ParamSpec('EKF2_GPS_CTRL', INT32, 0 if indoor else 7),
        ParamSpec('EKF2_HGT_REF', INT32, 0 if indoor else 1),
    ]


class ParameterTable:
    """Named, typed values with the parameter protocol's rules.

    Parameters
    ----------
    specs : sequence of ParamSpec
        In index order (``param_index`` of PARAM_VALUE).
    """

    def __init__(self, specs):
        self.specs = list(specs)
        self.index = {spec.name: i for i, spec in enumerate(self.specs)}
        if len(self.index) != len(self.specs):
            raise ValueError('parameter names must be unique')
        for spec in self.specs:
            if len(spec.name) > 16:
                raise ValueError(f'parameter name {spec.name!r} is longer than 16 characters')
        self.values = {spec.name: float(spec.default) for spec in self.specs}

    def __len__(self):
        return len(self.specs)

    def __contains__(self, name):
        return name in self.index

    def __getitem__(self, name):
        return self.values[name]

    def spec(self, name):
        """The :class:`ParamSpec` of ``name`` (``KeyError`` if there is none).

        Parameters
        ----------
        name : str
            Parameter name.
        """
        return self.specs[self.index[name]]

    def set(self, name, value):
        """Set ``name`` to ``value`` (rounded for integer types).

        Parameters
        ----------
        name : str
            Parameter name.
        value : float
            New value.

        Returns
        -------
        str or None
            Why it was refused (unknown name, non-finite, outside the type), or None when it
            was set.
        """
        if name not in self.index:
            return f'unknown parameter {name!r}'
        spec = self.spec(name)
        value = float(value)
        if not mav.param_in_range(value, spec.param_type):
            return f'{name}: {value} does not fit its type'
        if mav.param_is_integer(spec.param_type):
            value = float(round(value))
        self.values[name] = value
        return None

    def get(self, name, default=math.nan):
        """The value of ``name``, or ``default`` when there is no such parameter.

        Parameters
        ----------
        name : str
            Parameter name.
        default : float, optional
            Returned for an unknown name.
        """
        return self.values.get(name, default)
