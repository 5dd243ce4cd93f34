"""Flight limits are never exceeded, whatever the command (property tests)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_server.dynamics import KinematicFlight, wrap_angle

FLIGHT = KinematicFlight(v_min=12.0, v_max=35.0, accel_max=3.0, turn_rate_max=np.radians(15))
DT = 1.0

speeds = st.floats(12.0, 35.0)
angles = st.floats(-np.pi, np.pi)


@settings(max_examples=300, deadline=None)
@given(speeds, angles, st.floats(12.0, 35.0), angles, st.floats(0.01, 5.0))
def test_one_step_respects_limits(speed: float, heading: float, v_cmd: float, aim: float,
                                  dt: float) -> None:
    direction = np.array([[np.cos(aim), np.sin(aim), 0.0]])
    new_speed, new_heading = FLIGHT.step(np.array([speed]), np.array([heading]),
                                         np.array([v_cmd]), direction, dt)
    assert FLIGHT.v_min <= new_speed[0] <= FLIGHT.v_max
    assert abs(new_speed[0] - speed) <= FLIGHT.accel_max * dt + 1e-9
    turned = abs(wrap_angle(np.array([new_heading[0] - heading]))[0])
    assert turned <= FLIGHT.turn_rate_max * dt + 1e-9
    assert -np.pi <= new_heading[0] < np.pi


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(12.0, 35.0), angles), min_size=1, max_size=60))
def test_sequences_stay_in_envelope_and_converge(commands: list[tuple[float, float]]) -> None:
    speed, heading = np.array([20.0]), np.array([0.0])
    for v_cmd, aim in commands:
        direction = np.array([[np.cos(aim), np.sin(aim), 0.0]])
        speed, heading = FLIGHT.step(speed, heading, np.array([v_cmd]), direction, DT)
        assert FLIGHT.v_min <= speed[0] <= FLIGHT.v_max
    v_cmd, aim = commands[-1]
    direction = np.array([[np.cos(aim), np.sin(aim), 0.0]])
    for _ in range(30):  # long enough to finish any turn and speed change
        speed, heading = FLIGHT.step(speed, heading, np.array([v_cmd]), direction, DT)
    assert np.isclose(speed[0], v_cmd)
    assert abs(wrap_angle(np.array([heading[0] - aim]))[0]) < 1e-9


def test_turns_the_short_way_round() -> None:
    speed, heading = np.array([20.0]), np.array([np.radians(170)])
    aim = np.radians(-170)
    _, new = FLIGHT.step(speed, heading, speed, np.array([[np.cos(aim), np.sin(aim), 0]]), DT)
    assert np.isclose(new[0], np.radians(-175))  # 170 + 15 degrees, wrapped
