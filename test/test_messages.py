"""Every formation_msgs message and service goes through DDS intact (one in-process executor)."""

import importlib
import math
import random

import formation_msgs.msg
import formation_msgs.srv
import pytest
from rosidl_parser import definition

MESSAGES = ['SampledReference', 'FormationGoals', 'NominalPath', 'NominalPlan',
            'BSplineTrajectory', 'PlanCheck', 'TrajectorySet', 'TrackingStatus', 'VehicleState',
            'PlanStatus']
SERVICES = ['SwitchFormation', 'ListPatterns', 'Takeoff']

_INTS = {'int8': 7, 'uint8': 8, 'int16': 15, 'uint16': 16, 'int32': 31, 'uint32': 32,
         'int64': 63, 'uint64': 64, 'octet': 8, 'char': 8}


def _value(slot, rng, depth):
    if isinstance(slot, definition.BasicType):
        name = slot.typename
        if name == 'float':                  # float32: a value it holds exactly
            return rng.randrange(-800, 800) / 8.0 or 0.125
        if name == 'double':
            return round(rng.uniform(-100.0, 100.0), 3)
        if name == 'boolean':
            return True
        if name in _INTS:
            return rng.randrange(1, 2 ** min(_INTS[name], 16) - 1)
        raise AssertionError(f'unhandled basic type {name}')
    if isinstance(slot, (definition.UnboundedString, definition.BoundedString)):
        return f'text-{rng.randrange(1000)}'
    if isinstance(slot, definition.NamespacedType):
        module = importlib.import_module('.'.join(slot.namespaces))
        return filled(getattr(module, slot.name), rng, depth + 1)
    if isinstance(slot, (definition.UnboundedSequence, definition.BoundedSequence)):
        return [_value(slot.value_type, rng, depth) for _ in range(3 if depth < 3 else 1)]
    if isinstance(slot, definition.Array):
        return [_value(slot.value_type, rng, depth) for _ in range(slot.size)]
    raise AssertionError(f'unhandled slot type {slot!r}')


def filled(cls, rng, depth=0):
    """An instance of ``cls`` with every field, nested ones included, set to a non-default."""
    message = cls()
    for name, slot in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES):
        setattr(message, name, _value(slot, rng, depth))
    return message


def test_every_design_type_exists():
    for name in MESSAGES:
        assert hasattr(formation_msgs.msg, name), name
    for name in SERVICES:
        assert hasattr(formation_msgs.srv, name), name


def test_constants_replace_magic_strings():
    goals = formation_msgs.msg.FormationGoals
    assert goals.ASSIGNMENT_HUNGARIAN == 'hungarian' and goals.ASSIGNMENT_LABELLED == 'labelled'
    assert (goals.KIND_STATIC, goals.KIND_DYNAMIC) == (0, 1)
    request = formation_msgs.srv.SwitchFormation.Request
    assert request.PATTERN_PENTAGRAM == 'pentagram' and request.PATTERN_ROTATION == 'rotation'
    status = formation_msgs.msg.TrackingStatus
    assert len({status.STATE_HOLD, status.STATE_TRACKING, status.STATE_FINISHED,
                status.STATE_STALE}) == 4


@pytest.mark.parametrize('name', MESSAGES)
def test_message_round_trip(ros, name):
    cls = getattr(formation_msgs.msg, name)
    sent = filled(cls, random.Random(name))
    assert sent != cls(), 'the filler must change every field'
    received = ros.collect(cls, f'/roundtrip/{name.lower()}', 10)
    publisher = ros.publisher(cls, f'/roundtrip/{name.lower()}', 10)
    ros.wait_for(lambda: publisher.get_subscription_count() > 0, 5.0, 'the subscription match')
    publisher.publish(sent)
    ros.wait_for(lambda: received, 5.0, f'a {name} message')
    assert received[0] == sent


@pytest.mark.parametrize('name', SERVICES)
def test_service_round_trip(ros, name):
    cls = getattr(formation_msgs.srv, name)
    rng = random.Random(name)
    request = filled(cls.Request, rng)
    reply = filled(cls.Response, rng)
    seen = []

    def serve(req, response):
        seen.append(req)
        for field in cls.Response.get_fields_and_field_types():
            setattr(response, field, getattr(reply, field))
        return response

    server = ros.node(f'server_{name.lower()}')
    server.create_service(cls, f'/roundtrip/{name.lower()}', serve)
    response = ros.call(cls, f'/roundtrip/{name.lower()}', request, timeout=5.0)
    assert seen and seen[0] == request
    assert response == reply


def test_non_finite_floats_survive(ros):
    """inf is how PlanCheck says no pair ever overlapped vertically: it must go through."""
    check = formation_msgs.msg.PlanCheck(safe=True, min_horizontal_separation=math.inf)
    received = ros.collect(formation_msgs.msg.PlanCheck, '/roundtrip/inf')
    publisher = ros.publisher(formation_msgs.msg.PlanCheck, '/roundtrip/inf')
    ros.wait_for(lambda: publisher.get_subscription_count() > 0, 5.0, 'the subscription match')
    publisher.publish(check)
    ros.wait_for(lambda: received, 5.0, 'the PlanCheck')
    assert math.isinf(received[0].min_horizontal_separation)
