"""How the show tallies its switches: flown, refused, or held by a team hold (no ROS)."""

from formation_core.conversions import seconds_stamp
from formation_msgs.msg import TeamHold
from ground_station.cli import CommandError
from ground_station.commands.show import report_result
from ground_station.show import cutting_hold, ShowResult, StepResult
import pytest


def hold(hold_id, switch_id, stamp, reason):
    msg = TeamHold(hold_id=hold_id, switch_id=switch_id, reason=reason)
    msg.header.stamp = seconds_stamp(stamp)
    return msg


HOLDS = [hold(1, 0, 100.0, 'takeoff: plans of the previous flight end'),
         hold(2, 2, 131.0, 'drone_6: poses at 14 Hz, below min_pose_rate 15 Hz'),
         hold(3, 3, 170.0, 'land: show over')]


@pytest.mark.parametrize(('switch_id', 'ended', 'hold_id'), [
    (1, 122.3, None),         # the takeoff hold covers switch 0 only; the next came later
    (2, 139.9, 2),            # stopped mid-flight
    (3, 160.0, None),         # the landing hold came after its end
    (3, 175.0, 3),            # ... unless it came before
    (2, 131.0, None),         # a hold at the very end stopped nothing
])
def test_a_hold_before_the_end_of_a_switch_covering_it_cut_it_short(switch_id, ended, hold_id):
    found = cutting_hold(HOLDS, switch_id, ended)
    assert (found.hold_id if found else None) == hold_id


class _Show:
    sequence = ('circle', 'rectangle', 'heart')


def test_a_held_switch_is_not_flown_and_the_command_says_which(tmp_path, capsys):
    result = ShowResult(tmp_path, tmp_path / 'flight')
    result.steps = [StepResult('circle', True, '', 1, 8.0, 1.8, flown=True),
                    StepResult('rectangle', True, '', 2, 14.0, 1.8,
                               held='team hold 2: drone_6: poses at 14 Hz'),
                    StepResult('heart', True, '', 3, 9.0, 1.8, flown=True)]
    with pytest.raises(CommandError, match=r'^switches held: rectangle \(switch 2\): team '
                                           r'hold 2: drone_6: poses at 14 Hz$'):
        report_result('show', _Show(), result)
    assert 'show: 2 of 3 switches flown, 1 held; bag ' in capsys.readouterr().out
    result.steps[1] = StepResult('rectangle', True, '', 2, 14.0, 1.8, flown=True)
    assert report_result('show', _Show(), result) == 0
    assert 'show: 3 of 3 switches flown; bag ' in capsys.readouterr().out
