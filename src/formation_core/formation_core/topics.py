"""Topic and service names of the ground station, written once (see DESIGN.md).

Team-wide (reliable + transient-local, depth 1, unless noted):

=============================  ====================================  ========================
name                           type                                  publisher
=============================  ====================================  ========================
``GOALS``                      formation_msgs/FormationGoals         pattern_server
``NOMINAL``                    formation_msgs/NominalPlan            orca_planner
``TRAJECTORIES``               formation_msgs/TrajectorySet          spline_smoother
``PLAN_STATUS`` (volatile, 10) formation_msgs/PlanStatus             every planning stage
``SWITCH`` (service)           formation_msgs/SwitchFormation        pattern_server
``LIST_PATTERNS`` (service)    formation_msgs/ListPatterns           pattern_server
``TEAM_HOLD``                  formation_msgs/TeamHold               supervisor
``HEALTH``                     formation_msgs/TeamHealth             supervisor
``TAKEOFF`` (service)          formation_msgs/TeamTakeoff            supervisor
``LAND`` (service)             formation_msgs/TeamCommand            supervisor
``HOLD`` (service)             formation_msgs/TeamCommand            supervisor
``EMERGENCY_LAND`` (service)   formation_msgs/TeamCommand            supervisor
``MARKERS`` (volatile, 10)     visualization_msgs/MarkerArray        markers (ground_station)
=============================  ====================================  ========================

The supervisor also listens on a UNIX-domain socket per ROS domain
(:func:`supervisor_socket`), the ``formation`` command's discovery-free way to it.

Per drone, under ``/<drone>/``:

=============================  ====================================  ========================
function                       type                                  publisher
=============================  ====================================  ========================
``uwb_pose`` (sensor data)     geometry_msgs/PoseStamped             flight_sim (or UWB)
``external_nav_odom`` (sensor) nav_msgs/Odometry (position and       a fusion node (forwarded
                               velocity to forward as ODOMETRY)      by mavlink_bridge)
``ground_truth`` (sensor data) nav_msgs/Odometry                     flight_sim
``setpoint_accel`` (sensor)    geometry_msgs/AccelStamped            rpt_controller
``tracking`` (sensor data)     formation_msgs/TrackingStatus         rpt_controller
``mavlink_state`` (rel., 1)    formation_msgs/VehicleState           mavlink_bridge
``mavlink_odom`` (sensor)      nav_msgs/Odometry (LOCAL_POSITION_NED  mavlink_bridge
                               in ENU, ATTITUDE as orientation)
``arm_service``                std_srvs/SetBool                      mavlink_bridge
``mode_service``               std_srvs/Trigger (setpoint mode)      mavlink_bridge
``takeoff_service``            formation_msgs/Takeoff                mavlink_bridge
``land_service``               std_srvs/Trigger                      mavlink_bridge
=============================  ====================================  ========================
"""

import os

#: Frame of every pose, point and vector on the ROS side (ENU, metres).
WORLD_FRAME = 'world'

GOALS = '/formation/goals'
NOMINAL = '/formation/nominal'
TRAJECTORIES = '/formation/trajectories'
PLAN_STATUS = '/formation/plan_status'
SWITCH = '/formation/switch'
LIST_PATTERNS = '/formation/list_patterns'

# the supervisor (ground_station): team hold, health and team commands
TEAM_HOLD = '/formation/team_hold'
HEALTH = '/formation/health'
TAKEOFF = '/formation/takeoff'
LAND = '/formation/land'
HOLD = '/formation/hold'
EMERGENCY_LAND = '/formation/emergency_land'

# the live view for RViz2 and Foxglove (ground_station markers node), frame WORLD_FRAME
MARKERS = '/formation/markers'


def supervisor_socket(domain_id, uid=None):
    """Name of the supervisor's UNIX-domain socket for ROS domain ``domain_id``.

    An abstract socket name (Linux: no file, gone with the process that bound it, even after
    SIGKILL), as ``bytes`` with the leading NUL. It holds the user id and the domain id, so two
    users or two ROS domains (parallel test sessions) never reach each other's supervisor.

    Parameters
    ----------
    domain_id : int
        ROS domain id, 0..232.
    uid : int, optional
        User id; the current process's (``os.getuid()``) by default.
    """
    domain = int(domain_id)
    if not 0 <= domain <= 232:
        raise ValueError(f'ROS domain id must be in 0..232, got {domain_id!r}')
    uid = os.getuid() if uid is None else int(uid)
    return f'\0formation-supervisor-uid{uid}-domain{domain}'.encode()


def uwb_pose(drone):
    """UWB-like position of ``drone``: geometry_msgs/PoseStamped, sensor-data QoS.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/uwb/pose'


def external_nav_odom(drone):
    """Position with velocity of ``drone`` that the bridge forwards as MAVLink ``ODOMETRY``
    (``position_source: odometry``): nav_msgs/Odometry, sensor-data QoS.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/external_nav/odom'


def ground_truth(drone):
    """Simulator ground truth of ``drone``: nav_msgs/Odometry, sensor-data QoS.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/ground_truth/odom'


def setpoint_accel(drone):
    """Acceleration setpoint for ``drone``: geometry_msgs/AccelStamped, sensor-data QoS.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/setpoint/accel'


def tracking(drone):
    """Tracking status of ``drone``: formation_msgs/TrackingStatus.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/tracking'


def mavlink_state(drone):
    """Link and autopilot state of ``drone``: formation_msgs/VehicleState.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/mavlink/state'


def mavlink_odom(drone):
    """Autopilot telemetry of ``drone`` in ENU: nav_msgs/Odometry.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/mavlink/odom'


def arm_service(drone):
    """Arm (true) or disarm (false) ``drone``: std_srvs/SetBool.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/arm'


def mode_service(drone):
    """Switch ``drone`` to the mode that takes external setpoints: std_srvs/Trigger.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/set_setpoint_mode'


def takeoff_service(drone):
    """Take ``drone`` off to a height: formation_msgs/Takeoff.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/takeoff'


def land_service(drone):
    """Land ``drone``: std_srvs/Trigger.

    Parameters
    ----------
    drone : str
        Drone name.
    """
    return f'/{drone}/land'
