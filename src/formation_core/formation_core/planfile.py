"""Read and write the plan file of DESIGN.md (``formation-plan/1``, JSON).

``knots`` and ``control_points`` of every trajectory are exactly what
``scipy.interpolate.BSpline(knots, control_points, degree)`` takes; times are seconds from the
plan start, positions metres in the world frame (ENU).
"""

from dataclasses import dataclass, field
import json
import math

import numpy as np

from formation_core.bspline import BSplineCurve
from formation_core.flatness import ActuatorLimits
from formation_core.model import Limits, Room, Vehicle

FORMAT = 'formation-plan/1'


class PlanFileError(ValueError):
    """A plan file that cannot be read; the message says what is wrong in one line."""


@dataclass
class NominalPath:
    """A nominal path: ``points[k]`` (m) at ``k * dt`` s.

    Attributes
    ----------
    drone : str
        Name of the drone.
    dt : float
        Sample period, s.
    points : numpy.ndarray, shape (k, 3)
        Sampled positions, m, world ENU.
    """

    drone: str
    dt: float
    points: np.ndarray


@dataclass
class Plan:
    """The contents of a plan file.

    Attributes
    ----------
    drones : list of str
        Drone names, one per trajectory.
    trajectories : list of BSplineCurve
        One per drone, in ``drones`` order.
    vehicle, limits : Vehicle, Limits
        What the plan was made for.
    duration : float
        Common end time, s.
    nominal : list of NominalPath
        The nominal paths the trajectories were fitted to (may be empty).
    check : dict
        The plan checker's figures (``safe``, ``min_horizontal_separation``, ...).
    room : Room or None
    actuator : ActuatorLimits or None
        The tilt and thrust limits the plan was checked against (optional ``actuator``
        section: ``max_tilt`` in rad, ``thrust_min``/``thrust_max`` in m/s^2).
    info : dict
        Free-form provenance (how the plan was made: patterns, seed, time scaling, the plan
        time of every nominal sample); written only when not empty.
    """

    drones: list
    trajectories: list
    vehicle: Vehicle = field(default_factory=Vehicle)
    limits: Limits = field(default_factory=Limits)
    duration: float = 0.0
    nominal: list = field(default_factory=list)
    check: dict = field(default_factory=dict)
    room: Room = None
    actuator: ActuatorLimits = None
    info: dict = field(default_factory=dict)


def json_value(value):
    """Make numpy scalars and non-finite floats JSON friendly (inf as a string).

    Parameters
    ----------
    value : object
        A number, bool, string, sequence, array or dict of these; converted recursively.
    """
    if isinstance(value, dict):
        return {str(k): json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [json_value(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if math.isfinite(value):
            return value
        return 'inf' if value > 0 else '-inf' if value < 0 else 'nan'
    return value


def plan_to_dict(plan):
    """The JSON document of ``plan`` as a dict.

    Parameters
    ----------
    plan : Plan
        The plan; its drone names and trajectories must pair up.
    """
    if len(plan.drones) != len(plan.trajectories):
        raise ValueError(f'{len(plan.drones)} drone names for {len(plan.trajectories)} '
                         'trajectories')
    document = {
        'format': FORMAT,
        'frame': 'world',
        'vehicle': {'radius': plan.vehicle.radius, 'half_height': plan.vehicle.half_height},
        'limits': {'v_h': plan.limits.v_h, 'a_h': plan.limits.a_h,
                   'v_v': plan.limits.v_v, 'a_v': plan.limits.a_v},
        'duration': float(plan.duration),
        'trajectories': [
            {'drone': name, 'degree': curve.degree, 'knots': curve.knots.tolist(),
             'control_points': curve.control_points.tolist()}
            for name, curve in zip(plan.drones, plan.trajectories)],
        'nominal': [
            {'drone': path.drone, 'dt': float(path.dt),
             'points': np.asarray(path.points, dtype=float).tolist()}
            for path in plan.nominal],
        'check': json_value(plan.check),
    }
    if plan.room is not None:
        document['room'] = list(plan.room.bounds)
    if plan.actuator is not None:
        document['actuator'] = {'max_tilt': plan.actuator.max_tilt,
                                'thrust_min': plan.actuator.thrust_min,
                                'thrust_max': plan.actuator.thrust_max}
    if plan.info:
        document['info'] = json_value(plan.info)
    return document


def write_plan(path, plan):
    """Write ``plan`` to ``path`` as a ``formation-plan/1`` JSON document.

    Parameters
    ----------
    path : str or os.PathLike
        File to (over)write.
    plan : Plan
        The plan to write.
    """
    document = plan_to_dict(plan)
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(document, stream, indent=1)
        stream.write('\n')


def _need(mapping, key, where):
    if not isinstance(mapping, dict) or key not in mapping:
        raise PlanFileError(f'{where}: missing field {key!r}' if where
                            else f'missing field {key!r}')
    return mapping[key]


def _float(value, where):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlanFileError(f'{where}: expected a finite number, got {value!r}')
    return float(value)


def _check_value(value):
    if isinstance(value, str) and value in ('inf', '-inf', 'nan'):
        return float(value)
    if isinstance(value, dict):
        return {k: _check_value(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_check_value(v) for v in value]
    return value


def curve_from_dict(entry, where='', degree=None, name=None):
    """One plan-file trajectory (``knots``, ``control_points``, ``degree``) as a BSplineCurve.

    Parameters
    ----------
    entry : dict
        The trajectory object; other keys (``drone``) are not read.
    where : str
        What to call it in errors (prefix ``where: ``; none when empty).
    degree : int, optional
        Degree when the entry has none (default: ``degree`` is required).
    name : str, optional
        The drone, added to errors about the values: ``where (name): ...``.

    Raises
    ------
    PlanFileError
        A missing field (named) or values the curve refuses.
    """
    knots = _need(entry, 'knots', where)
    control_points = _need(entry, 'control_points', where)
    degree = _need(entry, 'degree', where) if degree is None else entry.get('degree', degree)
    try:
        return BSplineCurve(knots, control_points, degree)
    except (ValueError, TypeError) as error:
        label = f'{where} ({name})' if name else where
        raise PlanFileError(f'{label}: {error}' if label else str(error)) from None


def plan_from_dict(document, source='plan'):
    """Build a :class:`Plan` from a parsed ``formation-plan/1`` document.

    Parameters
    ----------
    document : dict
        The parsed JSON document.
    source : str, optional
        Where it came from (a file name), to prefix the :class:`PlanFileError` messages.
    """
    if not isinstance(document, dict):
        raise PlanFileError(f'{source}: expected a JSON object')
    if document.get('format') != FORMAT:
        raise PlanFileError(f'{source}: format is {document.get("format")!r}, expected {FORMAT!r}')
    if document.get('frame', 'world') != 'world':
        raise PlanFileError(f'{source}: frame is {document.get("frame")!r}, expected \'world\'')
    try:
        vehicle_doc = _need(document, 'vehicle', source)
        vehicle = Vehicle(_float(_need(vehicle_doc, 'radius', f'{source}: vehicle'),
                                 f'{source}: vehicle.radius'),
                          _float(_need(vehicle_doc, 'half_height', f'{source}: vehicle'),
                                 f'{source}: vehicle.half_height'))
        limits_doc = _need(document, 'limits', source)
        limits = Limits(*(_float(_need(limits_doc, key, f'{source}: limits'),
                                 f'{source}: limits.{key}')
                          for key in ('v_h', 'a_h', 'v_v', 'a_v')))
        room = Room.from_bounds(document['room']) if 'room' in document else None
        actuator = None
        if 'actuator' in document:
            actuator_doc = document['actuator']
            actuator = ActuatorLimits(*(_float(_need(actuator_doc, key, f'{source}: actuator'),
                                               f'{source}: actuator.{key}')
                                        for key in ('max_tilt', 'thrust_min', 'thrust_max')))
    except PlanFileError:
        raise
    except (ValueError, TypeError) as error:
        raise PlanFileError(f'{source}: {error}') from None
    duration = _float(_need(document, 'duration', source), f'{source}: duration')
    entries = _need(document, 'trajectories', source)
    if not isinstance(entries, list) or not entries:
        raise PlanFileError(f'{source}: trajectories must be a non-empty list')
    drones, curves = [], []
    for index, entry in enumerate(entries):
        where = f'{source}: trajectories[{index}]'
        name = _need(entry, 'drone', where)
        if not isinstance(name, str) or not name:
            raise PlanFileError(f'{where}.drone: expected a drone name')
        curve = curve_from_dict(entry, where, name=name)
        if curve.dimension != 3:
            raise PlanFileError(f'{where} ({name}): control points must be [x, y, z]')
        drones.append(name)
        curves.append(curve)
    if len(set(drones)) != len(drones):
        raise PlanFileError(f'{source}: a drone name appears twice in trajectories')
    nominal = []
    for index, entry in enumerate(document.get('nominal', [])):
        where = f'{source}: nominal[{index}]'
        points = np.asarray(_need(entry, 'points', where), dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
            raise PlanFileError(f'{where}.points: expected finite [x, y, z] rows')
        nominal.append(NominalPath(str(_need(entry, 'drone', where)),
                                   _float(_need(entry, 'dt', where), f'{where}.dt'), points))
    check = _check_value(document.get('check', {}))
    info = document.get('info', {})
    if not isinstance(info, dict):
        raise PlanFileError(f'{source}: info must be a JSON object')
    return Plan(drones, curves, vehicle, limits, duration, nominal, check, room, actuator,
                _check_value(info))


def read_plan(path):
    """Read the plan file at ``path``; :class:`PlanFileError` on anything unusable.

    Parameters
    ----------
    path : str or os.PathLike
        The plan file.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            document = json.load(stream)
    except OSError as error:
        raise PlanFileError(f'{path}: cannot read plan file: {error.strerror}') from None
    except json.JSONDecodeError as error:
        raise PlanFileError(f'{path}: not valid JSON: {error}') from None
    return plan_from_dict(document, str(path))
