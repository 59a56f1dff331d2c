"""The Fig. 8 safety stop state machine."""

from __future__ import annotations

import numpy as np
import pytest

from conav_drake.config import ConfigError
from conav_drake.control.safety_stop import SafetyStop, SafetyStopConfig

GO = np.array([[0.5, 0.1]])


def run(distances, config=None):
    stop = SafetyStop(config or SafetyStopConfig(resume_distance_m=0.2, resume_ticks=2))
    return [stop.step([d], GO) for d in distances]


def test_moves_while_in_contact():
    decisions = run([0.1, 0.2, 0.25])
    assert not any(d.stopped[0] for d in decisions)
    np.testing.assert_array_equal(decisions[-1].commands, GO)


def test_stops_beyond_the_contact_distance_and_zeroes_the_command():
    decisions = run([0.1, 0.26])
    assert decisions[1].stopped[0] and decisions[1].just_stopped[0]
    np.testing.assert_array_equal(decisions[1].commands, [[0.0, 0.0]])


def test_hysteresis_resumes_only_after_consecutive_ticks_inside_the_resume_distance():
    # 0.22 is back within 0.25 but not within the 0.20 resume distance: stay stopped.
    stopped = [d.stopped[0] for d in run([0.3, 0.22, 0.24, 0.19, 0.22, 0.19, 0.18, 0.1])]
    assert stopped == [True, True, True, True, True, True, False, False]


def test_resume_reports_the_transition():
    decisions = run([0.3, 0.1, 0.1])
    assert decisions[2].just_resumed[0] and not decisions[2].stopped[0]
    np.testing.assert_array_equal(decisions[2].commands, GO)


def test_unknown_patient_stops_when_configured():
    assert run([np.nan])[0].stopped[0]
    assert not run([np.inf], SafetyStopConfig(stop_when_patient_unknown=False))[0].stopped[0]


def test_batched_episodes_are_independent_and_reset_by_mask():
    stop = SafetyStop(SafetyStopConfig(resume_ticks=1), batch_size=3)
    decision = stop.step([0.1, 0.4, 0.3], np.ones((3, 2)))
    np.testing.assert_array_equal(decision.stopped, [False, True, True])
    np.testing.assert_array_equal(decision.commands[:, 0], [1.0, 0.0, 0.0])
    stop.reset(np.array([False, True, False]))
    np.testing.assert_array_equal(stop.stopped, [False, False, True])


def test_bad_inputs_name_the_field():
    with pytest.raises(ConfigError, match="resume_distance_m"):
        SafetyStopConfig(stop_distance_m=0.25, resume_distance_m=0.3)
    with pytest.raises(ValueError, match="contact_distances"):
        SafetyStop(batch_size=2).step([0.1], np.zeros((2, 2)))
    for bad in (np.nan, np.inf):
        with pytest.raises(ValueError, match="commands: must be finite"):
            SafetyStop().step([0.1], [[bad, 0.0]])


def test_memory_round_trip_resumes_the_same_machine():
    import numpy as np

    from conav_drake.control.safety_stop import SafetyStop

    a = SafetyStop(batch_size=2)
    a.step(np.array([0.3, 0.1]), np.ones((2, 2)))
    a.step(np.array([0.1, 0.1]), np.ones((2, 2)))
    b = SafetyStop(batch_size=2)
    b.set_memory(a.memory())
    for d in ([0.1, 0.3], [0.1, 0.1], [0.1, 0.1]):
        x, y = a.step(np.array(d), np.ones((2, 2))), b.step(np.array(d), np.ones((2, 2)))
        np.testing.assert_array_equal(x.commands, y.commands)
        np.testing.assert_array_equal(x.stopped, y.stopped)


def test_lookahead_stops_early_only_while_the_distance_grows():
    config = SafetyStopConfig(stop_distance_m=0.20, resume_distance_m=0.15, resume_ticks=1, lookahead_s=0.1)
    # 0.15 m growing at 0.8 m/s would be 0.23 m in 0.1 s: stop now. Shrinking, or slow: keep going.
    assert SafetyStop(config).step([0.15], GO, [0.8]).stopped[0]
    assert not SafetyStop(config).step([0.15], GO, [-3.0]).stopped[0]
    assert not SafetyStop(config).step([0.15], GO, [0.4]).stopped[0]
    # Without a look-ahead the rate is ignored: the paper's plain threshold.
    assert not SafetyStop(SafetyStopConfig(stop_distance_m=0.20)).step([0.15], GO, [5.0]).stopped[0]
    with pytest.raises(ValueError, match="growth_rates: needed with lookahead_s"):
        SafetyStop(config).step([0.15], GO)
    with pytest.raises(ValueError, match="growth_rates: must not be NaN where the distance is known"):
        SafetyStop(config).step([0.15], GO, [np.nan])
    assert SafetyStop(config).step([np.nan], GO, [np.nan]).stopped[0]  # no estimate: the unknown-patient rule
    with pytest.raises(ValueError, match=r"growth_rates: must have shape \(1,\)"):
        SafetyStop(config).step([0.15], GO, [0.1, 0.2])
    for bad in (-0.1, True):
        with pytest.raises(ConfigError, match="lookahead_s"):
            SafetyStopConfig(lookahead_s=bad)
