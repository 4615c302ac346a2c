"""The streaming rule, without a link: simulated time."""

from mavlink_bridge.stream import ACCELERATION, BRAKE, SetpointStream
import numpy as np
import pytest

A = (0.1, -0.2, 0.3)


def _drive(stream, rate, seconds, accepting=True, stream_required=False, tick=0.01,
           controller_until=None):
    """Offer setpoints at ``rate`` Hz and tick at 1/``tick``; return (time, what) sent."""
    sent = []
    next_setpoint = 0.0
    for k in range(int(round(seconds / tick))):
        now = k * tick
        if rate and now + 1e-9 >= next_setpoint and (controller_until is None
                                                     or now < controller_until):
            next_setpoint += 1.0 / rate
            if stream.offer(A, now, accepting):
                stream.sent(now)
                sent.append((now, 'new'))
        action = stream.due(now, accepting, stream_required)
        if action is not None:
            stream.sent(now)
            sent.append((now, action[0]))
    return sent


def test_forwards_at_the_controller_rate():
    sent = _drive(SetpointStream(0.5, 4.0), 50.0, 2.0)
    assert len(sent) == pytest.approx(100, abs=2)
    assert {what for _, what in sent} == {'new'}


@pytest.mark.parametrize('controller_rate', [1.0, 2.5])
def test_a_slow_controller_is_padded_to_the_floor(controller_rate):
    stream = SetpointStream(setpoint_timeout=1.5, min_rate=4.0)
    sent = _drive(stream, controller_rate, 4.0)
    gaps = np.diff([t for t, _ in sent])
    assert gaps.max() <= 0.25 + 1e-9
    assert ACCELERATION in {what for _, what in sent}      # the last setpoint repeated
    assert not stream.holding


@pytest.mark.parametrize('tick', [0.02, 0.03, 0.01])
@pytest.mark.parametrize('min_rate', [2.0, 4.0])
@pytest.mark.parametrize('setpoints', [True, False])        # repeats, or brakes
def test_the_floor_leaves_no_gap_longer_than_its_period(tick, min_rate, setpoints):
    # ticks on a fixed schedule, each up to 40 % of a tick late (a timer on a busy machine)
    rng = np.random.default_rng(7)
    stream = SetpointStream(setpoint_timeout=60.0, min_rate=min_rate, tick=tick)
    if setpoints:
        assert stream.offer(A, 0.0, True)
        stream.sent(0.0)
    sent = []
    for k in range(int(10.0 / tick)):
        now = k * tick + rng.uniform(0.0, 0.4 * tick)
        action = stream.due(now, True)
        if action is not None:
            stream.sent(now)
            sent.append((now, action[0]))
    assert {what for _, what in sent} == {ACCELERATION if setpoints else BRAKE}
    times = [t for t, _ in sent]
    gaps = np.diff(times)
    assert gaps.max() <= 1.0 / min_rate                               # PX4: above 2 Hz
    assert len(gaps) / (times[-1] - times[0]) > min_rate
    assert gaps.min() >= 1.0 / min_rate - 1.5 * tick                  # and not much above


def test_silence_brakes_once_reported_then_at_the_floor():
    stream = SetpointStream(setpoint_timeout=0.5, min_rate=2.0)
    sent = _drive(stream, 50.0, 3.0, controller_until=1.0)
    after = [(t, what) for t, what in sent if t >= 1.0]
    first_brake = next(t for t, what in after if what == BRAKE)
    assert first_brake == pytest.approx(1.5, abs=0.03)
    assert all(what == BRAKE for t, what in after if t >= first_brake)
    assert all(what != 'new' for t, what in after)
    assert np.diff([t for t, _ in after]).max() <= 0.5 + 1e-9
    assert stream.holding
    stream.offer(A, 3.0, True)
    assert not stream.holding


def test_nothing_goes_out_while_not_accepting():
    stream = SetpointStream()
    assert _drive(stream, 50.0, 1.0, accepting=False) == []
    assert stream.last_setpoint is None and not stream.holding


def test_a_required_stream_without_setpoints_sends_brakes_at_the_floor():
    stream = SetpointStream(0.5, 4.0)
    sent = _drive(stream, 50.0, 2.0, accepting=False, stream_required=True)
    assert {what for _, what in sent} == {BRAKE}
    assert len(sent) == pytest.approx(8, abs=1)
    assert not stream.holding


def test_accepting_without_any_setpoint_is_a_hold():
    stream = SetpointStream(0.5, 4.0)
    assert stream.due(0.0, True) == (BRAKE, None)
    assert stream.holding


@pytest.mark.parametrize('timeout, rate, tick', [
    (0.0, 4.0, 0.0), (0.5, 1.9, 0.0), (float('nan'), 4.0, 0.0), (0.5, 4.0, -0.02)])
def test_bad_settings(timeout, rate, tick):
    with pytest.raises(ValueError):
        SetpointStream(timeout, rate, tick)
