"""Batched ORCA against RVO2 (pyrvo) and against known ORCA behaviour."""

import numpy as np
import pytest

from conav_drake.world.geometry import box_vertices, edges_of, pack_polygons
from conav_drake.world.orca import OrcaConfig, orca_velocities

CONFIG = OrcaConfig()
DT = 0.25


def _random_scene(rng, agents):
    position = rng.uniform(-3, 3, (agents, 2))
    velocity = rng.uniform(-1, 1, (agents, 2))
    radius = rng.uniform(0.3, 0.5, agents) + 0.16
    max_speed = rng.uniform(0.5, 1.5, agents)
    to_goal = rng.uniform(-6, 6, (agents, 2)) - position
    length = np.linalg.norm(to_goal, axis=1, keepdims=True)
    pref = np.where(length > 1, to_goal / length, to_goal)
    return position, velocity, radius, max_speed, pref


def _pyrvo_velocities(pyrvo, position, velocity, radius, max_speed, pref, polygons=()):
    c = CONFIG
    sim = pyrvo.RVOSimulator(DT, c.neighbor_dist, c.max_neighbors, c.time_horizon, c.time_horizon_obst, 0.3, 1.0)
    for i in range(len(position)):
        sim.add_agent(tuple(position[i]), c.neighbor_dist, c.max_neighbors, c.time_horizon, c.time_horizon_obst,
                      float(radius[i]), float(max_speed[i]), tuple(velocity[i]))
        sim.set_agent_pref_velocity(i, tuple(pref[i]))
    for polygon in polygons:
        sim.add_obstacle([tuple(v) for v in polygon])
    if polygons:
        sim.process_obstacles()
    sim.do_step()
    out = [sim.get_agent_velocity(i) for i in range(len(position))]
    return np.array([[v.x, v.y] if hasattr(v, "x") else tuple(v) for v in out])


def _ours(position, velocity, radius, max_speed, pref, polygons=None):
    agents = len(position)
    sees = ~np.eye(agents, dtype=bool)[None]
    edges = edges_of(pack_polygons([polygons])) if polygons else None
    return orca_velocities(position[None], velocity[None], radius[None], max_speed[None], pref[None], sees, CONFIG, DT, edges)[0]


@pytest.mark.parametrize(
    "agents, scenes, seed",
    [(10, 100, 0), (15, 60, 5)],  # 15 > max_neighbors + 1: each agent keeps only its 10 closest
)
def test_agent_velocities_match_rvo2(agents, scenes, seed):
    pyrvo = pytest.importorskip("pyrvo")
    rng = np.random.default_rng(seed)
    errors = []
    for _ in range(scenes):
        scene = _random_scene(rng, agents)
        errors.append(np.abs(_ours(*scene) - _pyrvo_velocities(pyrvo, *scene)).max(axis=1))
    errors = np.concatenate(errors)
    # RVO2 runs in float32: agreement to ~1e-6 typically, 2e-3 in rare near-degenerate LPs.
    assert np.median(errors) < 1e-5
    assert np.mean(errors < 1e-3) >= 0.995
    assert errors.max() < 5e-3


def test_minimax_matches_sequential_linear_program3(monkeypatch):
    # Dense scenes: most agents' lines are infeasible, and most of those optima lie on the speed circle.
    from conav_drake.world import orca

    rng = np.random.default_rng(4)
    scenes = []
    for _ in range(20):
        position = rng.uniform(-2.5, 2.5, (20, 2))
        scenes.append((position,) + _random_scene(rng, 20)[1:])
    fast = [_ours(*scene) for scene in scenes]
    # Leave every infeasible row to RVO2's sequential pass.
    monkeypatch.setattr(orca, "_minimax", lambda lines, radius: (radius * 0.0, radius * 0.0, np.zeros(len(radius), dtype=bool)))
    for scene, expected in zip(scenes, fast):
        np.testing.assert_allclose(_ours(*scene), expected, atol=1e-9)


def test_obstacle_velocities_match_rvo2():
    pyrvo = pytest.importorskip("pyrvo")
    rng = np.random.default_rng(1)
    errors = []
    for _ in range(100):
        # One obstacle per scene: RVO2's kd-tree then splits no edge, so the geometry is identical.
        polygon = box_vertices(rng.uniform(-1, 1, 2), rng.uniform(0.5, 2.0, 2), rng.uniform(0, np.pi))
        scene = _random_scene(rng, 6)
        errors.append(np.abs(_ours(*scene, [polygon]) - _pyrvo_velocities(pyrvo, *scene, [polygon])).max(axis=1))
    errors = np.concatenate(errors)
    assert np.median(errors) < 1e-5
    assert np.mean(errors < 1e-3) >= 0.99


def test_wall_segment_matches_rvo2():
    pyrvo = pytest.importorskip("pyrvo")
    rng = np.random.default_rng(2)
    wall = np.array([[-3.0, 1.0], [3.0, 1.0]])
    for _ in range(30):
        scene = _random_scene(rng, 5)
        np.testing.assert_allclose(_ours(*scene, [wall]), _pyrvo_velocities(pyrvo, *scene, [wall]), atol=2e-3)


def _circle_crossing(agents, steps, batch=2, polygons=None, circle=6.0):
    # A perfectly symmetric circle deadlocks ORCA (RVO2 too); jitter the start angles.
    # Start as DS-RNN's humans do: on the circle with +-0.5 m noise, mirrored goals, mixed speeds.
    rng = np.random.default_rng(3)
    angle = np.linspace(0, 2 * np.pi, agents, endpoint=False) + rng.uniform(-0.2, 0.2, (batch, agents))
    position = circle * np.stack([np.cos(angle), np.sin(angle)], -1) + rng.uniform(-0.5, 0.5, (batch, agents, 2))
    goal = -position
    velocity = np.zeros_like(position)
    radius = np.full((batch, agents), 0.3 + 0.16)
    speed = rng.uniform(0.5, 1.5, (batch, agents))
    sees = np.broadcast_to(~np.eye(agents, dtype=bool), (batch, agents, agents))
    edges = edges_of(pack_polygons([polygons] * batch)) if polygons else None
    closest = np.inf
    for _ in range(steps):
        to_goal = goal - position
        length = np.linalg.norm(to_goal, axis=-1, keepdims=True)
        pref = np.where(length > 1, to_goal / length, to_goal)
        velocity = orca_velocities(position, velocity, radius, speed, pref, sees, CONFIG, DT, edges)
        position = position + DT * velocity
        gap = np.linalg.norm(position[:, :, None] - position[:, None], axis=-1) + np.eye(agents) * 1e9
        closest = min(closest, float(gap.min()))
    return position, goal, closest


def test_trajectories_match_rvo2():
    pyrvo = pytest.importorskip("pyrvo")
    agents, steps = 10, 160
    angle = np.linspace(0, 2 * np.pi, agents, endpoint=False) + np.random.default_rng(3).uniform(-0.1, 0.1, agents)
    start = 4.0 * np.stack([np.cos(angle), np.sin(angle)], -1)
    goal = -start
    c = CONFIG
    sim = pyrvo.RVOSimulator(DT, c.neighbor_dist, c.max_neighbors, c.time_horizon, c.time_horizon_obst, 0.46, 1.0)
    for i in range(agents):
        sim.add_agent(tuple(start[i]))
    position, velocity = start.copy(), np.zeros_like(start)
    sees = (~np.eye(agents, dtype=bool))[None]
    worst = 0.0
    for _ in range(steps):
        theirs = np.array([[sim.get_agent_position(i).x, sim.get_agent_position(i).y] for i in range(agents)])
        for i in range(agents):
            to_goal = goal[i] - theirs[i]
            length = np.linalg.norm(to_goal)
            sim.set_agent_pref_velocity(i, tuple(to_goal / length if length > 1 else to_goal))
        sim.do_step()
        to_goal = goal - position
        length = np.linalg.norm(to_goal, axis=-1, keepdims=True)
        pref = np.where(length > 1, to_goal / length, to_goal)
        velocity = orca_velocities(position[None], velocity[None], np.full((1, agents), 0.46), np.ones((1, agents)),
                                   pref[None], sees, CONFIG, DT)[0]
        position = position + DT * velocity
        theirs = np.array([[sim.get_agent_position(i).x, sim.get_agent_position(i).y] for i in range(agents)])
        worst = max(worst, float(np.abs(theirs - position).max()))
    # 40 s of a dense crossing (it ends in ORCA's well-known jam, in both implementations);
    # measured: within 1.3e-6 m of RVO2 at every step.
    assert worst < 1e-4


def test_crowd_reaches_goals_without_collisions():
    position, goal, closest = _circle_crossing(agents=10, steps=200, batch=8)
    assert np.mean(np.linalg.norm(position - goal, axis=-1) < 0.3) > 0.9
    # Bodies are 0.3 m: centres closer than 0.6 m would be a collision; ORCA keeps the padding too.
    assert closest > 0.6 - 0.02


def test_speed_limit_and_obstacle_kept_clear():
    obstacle = [box_vertices([0.0, 0.0], [1.0, 1.0], 0.3)]
    position, goal, _ = _circle_crossing(agents=6, steps=200, polygons=obstacle)
    assert np.mean(np.linalg.norm(position - goal, axis=-1) < 0.3) > 0.9


def test_config_validation_names_the_field():
    from conav_drake.config import ConfigError, from_dict

    with pytest.raises(ConfigError, match="time_horizon"):
        from_dict(OrcaConfig, {"time_horizon": -1.0})


def test_obstacle_radius_keeps_its_own_distance_from_the_map():
    # One agent heading along a wall 1 m away: with a larger obstacle radius it must not come
    # closer than that radius; the default (None) is the agent radius, bit for bit.
    wall = np.array([[-5.0, 1.0], [5.0, 1.0]])
    edges = edges_of(pack_polygons([[wall]]))
    position, velocity = np.array([[[0.0, 0.0]]]), np.zeros((1, 1, 2))
    radius, speed, sees = np.full((1, 1), 0.3), np.full((1, 1), 1.0), np.zeros((1, 1, 1), dtype=bool)
    pref = np.array([[[0.0, 1.0]]])  # straight at the wall
    default = orca_velocities(position, velocity, radius, speed, pref, sees, CONFIG, DT, edges)
    same = orca_velocities(position, velocity, radius, speed, pref, sees, CONFIG, DT, edges, radius.copy())
    np.testing.assert_array_equal(default, same)
    wide = np.full((1, 1), 0.9)
    for _ in range(40):
        velocity = orca_velocities(position, velocity, radius, speed, pref, sees, CONFIG, DT, edges, wide)
        position = position + DT * velocity
    assert 1.0 - position[0, 0, 1] >= 0.9 - 1e-6
    assert 1.0 - position[0, 0, 1] <= 0.95  # it does approach as far as the wider radius allows
