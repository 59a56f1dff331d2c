"""SafetyFilter and SafetyStop LeafSystems: thin wrappers over conav_drake.control."""

import math

import numpy as np
import pytest

from conav_drake import platform
from conav_drake.control.safety_filter import SafetyFilterConfig
from conav_drake.control.safety_stop import SafetyStopConfig
from conav_drake.systems.safety_filter import SafetyFilter
from conav_drake.systems.safety_stop import SafetyStop

HANDLE = np.asarray(platform.HANDLE_IN_BASE[:2])


def make_filter(humans):
    radii = np.full(len(humans), 0.3)
    system = SafetyFilter(SafetyFilterConfig(), platform.BASE_CIRCUMSCRIBED_RADIUS_M, radii, np.ones(len(humans), bool), np.zeros((0, 2, 2)))
    context = system.CreateDefaultContext()
    states = np.hstack([np.asarray(humans, float).reshape(-1, 2), np.zeros((len(humans), 2))])
    system.get_input_port(1).FixValue(context, [0.0, 0.0, 0.0, 0.0])
    system.get_input_port(2).FixValue(context, [0.0])
    system.get_input_port(3).FixValue(context, states.ravel())
    system.get_input_port(4).FixValue(context, [*HANDLE, 0.0, 0.0])
    return system, context


def test_filter_passes_a_safe_command_and_projects_an_unsafe_one():
    system, context = make_filter([[5.0, 5.0]])
    system.get_input_port(0).FixValue(context, [0.05, 0.0])
    system.ExecuteForcedEvents(context)
    np.testing.assert_allclose(system.get_output_port(0).Eval(context), [0.05, 0.0], atol=1e-6)
    assert system.get_output_port(1).Eval(context)[0] == 0.0

    system, context = make_filter([[1.2, 0.0]])  # a human just ahead
    system.get_input_port(0).FixValue(context, [1.0, 0.0])
    system.ExecuteForcedEvents(context)
    u = system.get_output_port(0).Eval(context)
    assert u[0] < 1.0 - 1e-3
    assert system.get_output_port(1).Eval(context)[0] == 1.0
    assert system.get_output_port(2).Eval(context)[0] == pytest.approx(np.linalg.norm(u - [1.0, 0.0]))


def test_filter_nan_command_is_a_clear_error():
    system, context = make_filter([[5.0, 5.0]])
    system.get_input_port(0).FixValue(context, [math.nan, 0.0])
    with pytest.raises(ValueError, match="u_policy"):
        system.ExecuteForcedEvents(context)


def make_stop():
    system = SafetyStop(SafetyStopConfig(), period_s=0.25)
    context = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(context, [0.5, 0.0])
    system.get_input_port(1).FixValue(context, [0.0, 0.0, 0.0, 0.0])
    system.get_input_port(2).FixValue(context, [0.0])
    return system, context


def test_stop_state_machine_in_the_context():
    system, context = make_stop()
    sequence = [(0.0, False), (0.30, True), (0.10, True), (0.10, False), (0.24, False), (math.nan, True)]
    for offset, stopped in sequence:
        # No estimate: a NaN position, as the GaitEkf writes it before it has a track.
        hands = [HANDLE[0] - offset, HANDLE[1], 0.0, 0.0] if math.isfinite(offset) else [math.nan, math.nan, 0.0, 0.0]
        system.get_input_port(3).FixValue(context, hands)
        system.ExecuteForcedEvents(context)
        assert bool(system.get_output_port(1).Eval(context)[0]) == stopped, offset
        command = system.get_output_port(0).Eval(context)
        np.testing.assert_allclose(command, [0.0, 0.0] if stopped else [0.5, 0.0])
    assert system.get_output_port(2).Eval(context)[0] == math.inf
    with pytest.raises(ValueError, match="period_s"):
        SafetyStop(SafetyStopConfig(), period_s=0.0)


def test_stop_looks_ahead_along_the_base_velocity():
    system = SafetyStop(SafetyStopConfig(stop_distance_m=0.20, lookahead_s=0.1), period_s=0.05)
    def stops(velocity, command, yaw=0.0):
        context = system.CreateDefaultContext()
        turn = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
        handle = turn @ np.asarray(HANDLE[:2])
        system.get_input_port(0).FixValue(context, turn @ np.asarray(command))
        system.get_input_port(1).FixValue(context, [0.0, 0.0, *(turn @ np.asarray(velocity))])
        system.get_input_port(2).FixValue(context, [yaw])
        hands = handle - turn @ np.array([0.15, 0.0])  # 0.15 m behind the handle, in the base's frame
        system.get_input_port(3).FixValue(context, [*hands, 0.0, 0.0])
        system.ExecuteForcedEvents(context)
        return bool(system.get_output_port(1).Eval(context)[0])

    # 0.15 m + 0.1 s x 0.8 m/s > 0.20 m: the handle leaving the hands stops the base, coming back does not.
    assert stops([0.8, 0.0], [0.0, 0.0]) and not stops([-0.8, 0.0], [-0.8, 0.0])
    assert stops([0.0, 0.0], [0.8, 0.0])  # a new command the base has not yet reached counts too
    assert not stops([0.3, 0.0], [0.3, 0.0])  # 0.18 m: keep going
    assert stops([0.8, 0.0], [0.0, 0.0], yaw=2.0) and not stops([-0.8, 0.0], [-0.8, 0.0], yaw=2.0)  # any heading


def test_faulty_inputs_are_errors_naming_the_port_never_a_silent_no_estimate():
    half_nan = [math.nan, HANDLE[1], 0.0, 0.0]  # not "no estimate": a fault upstream
    system, context = make_filter([[5.0, 5.0]])
    system.get_input_port(0).FixValue(context, [0.5, 0.0])
    system.get_input_port(4).FixValue(context, half_nan)
    with pytest.raises(ValueError, match="patient_estimate: must be finite"):
        system.ExecuteForcedEvents(context)
    system.get_input_port(4).FixValue(context, [*HANDLE, math.inf, 0.0])
    with pytest.raises(ValueError, match="patient_estimate: must be finite"):
        system.ExecuteForcedEvents(context)

    for port, value, message in ((3, half_nan, "patient_estimate: must be finite"),
                                 (1, [math.nan, 0.0, 0.0, 0.0], "robot_state and robot_yaw must be finite"),
                                 (2, [math.inf], "robot_state and robot_yaw must be finite"),
                                 (0, [math.inf, 0.0], "commands: must be finite")):
        system, context = make_stop()
        system.get_input_port(3).FixValue(context, [*HANDLE, 0.0, 0.0])
        system.get_input_port(port).FixValue(context, value)
        with pytest.raises(ValueError, match=message):
            system.ExecuteForcedEvents(context)
