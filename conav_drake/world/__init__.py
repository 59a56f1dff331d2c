"""The fast batched co-navigation world (DESIGN.md "Fast environment"; docs/world.md).

B independent episodes of robot, patient, crowd and static obstacles advance together in plain
numpy (never pydrake):

    from conav_drake.world.config import scenario_config
    from conav_drake.world.world import CoNavWorld
    from conav_drake.world.policies import make_policy

    world = CoNavWorld(scenario_config("circle_crossing", humans=10), num_envs=64, seed=0)
    policy = make_policy("orca", world)
    obs = world.reset()
    obs, reward, terminated, truncated, info = world.step(policy(obs))
    policy.reset(terminated | truncated)

Policy protocol (conav_drake.world.policies): a policy is a callable `obs -> actions (B, 2)`
(robot velocity commands in the world frame, m/s; the world scales commands above v_max down to
v_max) with a `reset(done)` hook taking the (B,) bool mask of episodes that just ended and were
reset in place. A safety filter wraps any policy as `Filtered(policy, filter)` with
`filter(obs, actions) -> actions`; it may read the world's state arrays (`robot_position`,
`robot_heading`, `human_position`, `human_velocity`, `human_radius`, `human_present`, `edges`,
`patient_position`, `handle_position()`).

Modules: config (typed scenario configs), scenarios (layouts, bounded placement), orca and
social_force (crowd models), patients, reward (Eq. 5/6, outcomes), observation (spaces), world
(the batched state and step), envs (gymnasium vector and single env), policies.
"""
