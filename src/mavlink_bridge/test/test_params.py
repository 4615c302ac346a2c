"""The failsafe parameter protocol of the bridge (pure: no link, time passed in)."""

from formation_core import mavlink as mav
from mavlink_bridge.params import ParameterSession
import pytest

REAL32, INT8 = mav.PARAM_REAL32, mav.PARAM_INT8


def test_read_set_read_back_and_restore_only_what_changed():
    session = ParameterSession([('GUID_TIMEOUT', 0.5), ('FS_GCS_TIMEOUT', 10.0)], retry=1.0)
    assert session.due(0.0) == [('read', 'GUID_TIMEOUT'), ('read', 'FS_GCS_TIMEOUT')]
    assert session.due(0.5) == []                                  # waits for the retry
    assert session.on_value('GUID_TIMEOUT', 3.0, REAL32, 0.6)
    assert session.on_value('FS_GCS_TIMEOUT', 10.0, REAL32, 0.6)   # already as wanted
    assert not session.on_value('OTHER', 1.0, REAL32, 0.6)
    assert session.due(0.7) == [('set', 'GUID_TIMEOUT', 0.5, REAL32)]
    assert session.status() == 'setting' and not session.ok
    session.on_value('GUID_TIMEOUT', 0.5, REAL32, 0.8)
    assert session.ok and session.status() == 'set'
    assert session.summary() == 'GUID_TIMEOUT=0.5 (was 3), FS_GCS_TIMEOUT=10'
    assert session.restore_plan() == [('GUID_TIMEOUT', 3.0, REAL32)]
    session.start()                                    # a reconnection keeps the original
    session.on_value('GUID_TIMEOUT', 0.5, REAL32, 5.0)
    assert session.restore_plan() == [('GUID_TIMEOUT', 3.0, REAL32)]


def test_a_renamed_parameter_is_tried_under_its_other_name_then_fails():
    session = ParameterSession([('MAV_GCS_SYSID|SYSID_MYGCS', 255)], retry=1.0, attempts=2)
    sent = [a for t in range(6) for a in session.due(float(t))]
    assert sent == [('read', 'MAV_GCS_SYSID'), ('read', 'MAV_GCS_SYSID'),
                    ('read', 'SYSID_MYGCS'), ('read', 'SYSID_MYGCS')]
    assert session.finished and not session.ok
    assert 'no PARAM_VALUE for MAV_GCS_SYSID or SYSID_MYGCS' in session.status()


def test_a_value_that_does_not_stick_fails_with_the_value_read():
    session = ParameterSession([('FS_GCS_ENABLE', 5)], retry=1.0, attempts=2)
    session.due(0.0)
    session.on_value('FS_GCS_ENABLE', 0, INT8, 0.1)
    for t in (0.2, 1.2):
        assert session.due(t) == [('set', 'FS_GCS_ENABLE', 5.0, INT8)]
        session.on_value('FS_GCS_ENABLE', 0, INT8, t + 0.1)
    session.due(2.5)
    assert session.failures == ['FS_GCS_ENABLE: reads back 0 after 2 PARAM_SETs of 5']


@pytest.mark.parametrize('kwargs', [{'retry': 0.0}, {'attempts': 0},
                                    {'wanted': [('X', float('nan'))]}])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        ParameterSession(**kwargs)
