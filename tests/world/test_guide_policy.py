"""The privileged `guide` teacher: ORCA around the patient-following command, map-aware."""

import dataclasses
import json

import numpy as np

from conav_drake.cli import main
from conav_drake.evaluate import run_episodes, summarize
from conav_drake.world.config import scenario_config
from conav_drake.world.policies import make_policy
from conav_drake.world.world import CoNavWorld


def rates(policy: str, scenario, episodes: int = 48) -> dict:
    world = CoNavWorld(scenario, 16, seed=3)
    return summarize(run_episodes(world, make_policy(policy, world), episodes))["metrics"]


def test_guide_keeps_contact_like_patient_follow_and_avoids_people_like_orca():
    scenario = scenario_config("circle_crossing", humans=10)
    guide, follow, orca = (rates(name, scenario) for name in ("guide", "patient_follow", "orca"))
    assert guide["collision_dynamic"] < follow["collision_dynamic"]
    assert guide["contact_loss"] < orca["contact_loss"]
    assert guide["success"] > max(follow["success"], orca["success"])


def test_guide_passes_the_corridor_furniture_keeping_contact():
    scenario = scenario_config("hospital_corridor", humans=0)
    guide, orca = rates("guide", scenario, 32), rates("orca", scenario, 32)
    assert guide["collision_static"] == 0.0
    assert guide["success"] >= 0.6
    assert guide["contact_loss"] < orca["contact_loss"]


def test_guide_crosses_the_furnished_ward_among_people_who_step_aside():
    # The teacher V2 imitates (Table 2's scene): it must clear the furniture and the people.
    guide = rates("guide", scenario_config("ward_crossing", humans=5, crowd_reacts=True))
    assert guide["collision_static"] == 0.0
    assert guide["success"] >= 0.8


def test_following_the_plans_waypoint_alone_clears_the_furniture_that_heading_for_the_goal_hits():
    # What the `waypoint` observation is worth (docs/policy.md, session 5).
    empty_ward = scenario_config("ward_crossing", humans=0)
    path, straight = rates("path_follow", empty_ward, 32), rates("patient_follow", empty_ward, 32)
    assert path["collision_static"] <= 0.1 < straight["collision_static"]
    assert path["success"] >= 0.8


def test_local_guide_keeps_off_the_furniture_without_the_global_plan():
    scenario = scenario_config("ward_crossing", humans=5, crowd_reacts=True)
    world = CoNavWorld(scenario, 4, seed=0)
    local = make_policy("local_guide", world)
    assert local.follow.planner is None and make_policy("guide", world).follow.planner is not None
    metrics = rates("local_guide", scenario)
    assert metrics["collision_static"] == 0.0
    assert metrics["success"] >= 0.4


def test_evaluate_cli_crowd_reacts_override(tmp_path):
    out = {}
    for reacts in ("yes", "no"):
        path = tmp_path / f"{reacts}.json"
        assert main(["evaluate", "--policy", "straight", "--scenario", "circle_crossing", "--humans", "10",
                     "--crowd-reacts", reacts, "--episodes", "32", "--seed", "2", "--json", str(path)]) == 0
        out[reacts] = json.loads(path.read_text())["metrics"]
    # Humans that step aside are run into less often by a robot that drives straight at its goal.
    assert out["yes"]["collision_dynamic"] < out["no"]["collision_dynamic"]
    assert np.isfinite(out["yes"]["success"])


def test_the_guide_drives_the_same_whatever_goal_the_observation_shows():
    # It reads the true goal and plans itself, so a student's waypoint input does not change its labels.
    scenario = scenario_config("ward_crossing", humans=3, crowd_reacts=True)
    waypoint = dataclasses.replace(scenario, observation=dataclasses.replace(scenario.observation, goal_input="waypoint"))
    outcomes = []
    for config in (scenario, waypoint):
        world = CoNavWorld(config, 8, seed=5)
        records = run_episodes(world, make_policy("guide", world), 16)
        outcomes.append((records["outcome"], records["nav_time_s"]))
    np.testing.assert_array_equal(outcomes[0][0], outcomes[1][0])
    np.testing.assert_array_equal(outcomes[0][1], outcomes[1][1])
