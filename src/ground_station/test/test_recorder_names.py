"""The recorder takes the team config's drone-name rule (formation_core.validate)."""

from formation_testing.harness import RosHarness
from ground_station.recorder_node import RecorderNode
import pytest
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter


@pytest.fixture
def ros():
    harness = RosHarness()
    yield harness
    harness.close()


@pytest.mark.parametrize('drones, words', [
    (['_drone'], 'not a drone name'), (['drone_0', 'drone_0'], 'unique'),
    (['0drone'], 'not a drone name'), (['drone-1'], 'not a drone name'),
])
def test_bad_drone_names_are_refused_at_start(ros, tmp_path, drones, words):
    with pytest.raises((ValueError, ParameterException), match=words):
        RecorderNode(context=ros.context, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'bag')), Parameter('drones', value=drones)])
    assert not (tmp_path / 'bag').exists()
