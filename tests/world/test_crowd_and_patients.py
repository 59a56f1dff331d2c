"""Social force behaviour and the two patient models."""

import numpy as np

from conav_drake.world.config import PatientConfig
from conav_drake.world.geometry import edges_of, pack_polygons
from conav_drake.world.patients import PatientState, patient_velocity
from conav_drake.world.social_force import SocialForceConfig, social_force_velocities


def _walk(position, goal, steps, polygons=None, speed=1.0):
    b, a, _ = position.shape
    velocity = np.zeros_like(position)
    radius = np.full((b, a), 0.3)
    sees = np.broadcast_to(~np.eye(a, dtype=bool), (b, a, a))
    edges = edges_of(pack_polygons([polygons] * b)) if polygons else None
    closest, speeds = np.inf, []
    for _ in range(steps):
        velocity = social_force_velocities(position, velocity, radius, np.full((b, a), speed), goal, sees, SocialForceConfig(), 0.25, edges)
        position = position + 0.25 * velocity
        speeds.append(np.linalg.norm(velocity, axis=-1).max())
        if a > 1:
            gap = np.linalg.norm(position[:, :, None] - position[:, None], axis=-1) + np.eye(a) * 1e9
            closest = min(closest, gap.min())
    return position, closest, max(speeds)


def test_social_force_head_on_pedestrians_pass_each_other():
    # Opposite lanes 0.6 m apart (centre to centre): bodies of 0.3 m would touch without repulsion.
    start = np.array([[[-4.0, 0.3], [4.0, -0.3]]])
    goal = start * np.array([-1.0, 1.0])
    position, closest, top = _walk(start, goal, 60)
    assert np.all(np.linalg.norm(position - goal, axis=-1) < 0.5)
    assert closest > 0.45  # two 0.3 m bodies would overlap below 0.6; they brush but do not pass through
    assert top <= 1.3 + 1e-9  # Helbing-Molnar's cap, 1.3 v0


def test_social_force_wall_repels():
    wall = [np.array([[-5.0, 0.5], [5.0, 0.5]])]
    start = np.array([[[-4.0, 0.0]]])
    goal = np.array([[[4.0, 0.0]]])
    free, _, _ = _walk(start.copy(), goal, 20)
    walled, _, _ = _walk(start.copy(), goal, 20, polygons=wall)
    assert walled[0, 0, 1] < free[0, 0, 1] - 0.05


def _offsets(model, robot_velocity, steps=40, batch=2000, seed=0):
    config = PatientConfig(model=model, stop_rate_per_s=0.0)
    rng = np.random.default_rng(seed)
    state = PatientState.zeros(batch, config)
    hands = np.zeros((batch, 2))
    handle = np.zeros((batch, 2))
    worst = np.zeros(batch)
    for t in range(steps):
        v = robot_velocity(t) * np.ones((batch, 2))
        hv = patient_velocity(config, state, rng, v, hands, handle, 0.25)
        handle = handle + 0.25 * v
        hands = hands + 0.25 * hv
        worst = np.maximum(worst, np.linalg.norm(handle - hands, axis=-1))
    return handle - hands, worst


def test_paper_patient_offset_is_a_random_walk():
    offset, _ = _offsets("paper", lambda t: np.array([0.5, 0.0]), steps=16)
    # Eq. 7: after n steps the per-axis std is sigma * dt * sqrt(n) = 1.0 * 0.25 * 4 = 1 m.
    assert abs(np.std(offset[:, 0]) - 1.0) < 0.06


def test_coupled_patient_keeps_contact_with_a_smooth_robot():
    ramp = lambda t: np.array([min(1.0, 0.1 * t), 0.0])  # 0.4 m/s^2 start, then 1 m/s
    _, worst = _offsets("coupled", ramp)
    assert np.mean(worst > 0.25) < 0.01


def test_coupled_patient_loses_a_jerking_robot():
    jerk = lambda t: np.array([1.0 if t % 8 < 4 else -1.0, 0.0])  # reverses at 8 m/s^2
    _, worst = _offsets("coupled", jerk)
    assert np.mean(worst > 0.25) > 0.9


def test_coupled_patient_pauses():
    config = PatientConfig(stop_rate_per_s=4.0, mean_stop_duration_s=10.0)  # pauses almost at once
    rng = np.random.default_rng(0)
    state = PatientState.zeros(500, config)
    v = None
    for _ in range(4):
        v = patient_velocity(config, state, rng, np.ones((500, 2)), np.zeros((500, 2)), np.zeros((500, 2)), 0.25)
    assert np.mean(np.all(v == 0.0, axis=1)) > 0.9
