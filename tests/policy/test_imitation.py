"""Imitation warm start (DAgger): the network learns the teacher, the schedule, exact resume."""

import dataclasses

import numpy as np
import pytest
import torch
from test_ppo_training import TINY

from conav_drake.policy.imitation import ImitationConfig, ImitationTrainer
from conav_drake.policy.ppo import PPOConfig, make_network_for
from conav_drake.world.config import scenario_config
from conav_drake.world.envs import CoNavVectorEnv


def teacher_agreement(trainer: ImitationTrainer, batch: dict) -> float:
    """Mean distance (m/s) between the network's mean and the teacher on a rollout."""
    with torch.no_grad():
        mean, _, _ = trainer.evaluate_sequence(batch["obs"], batch["starts"], batch["initial_hidden"])
    return float(np.mean(np.linalg.norm((mean - batch["labels"]).numpy(), axis=-1)))


def make_imitation(out_dir, total_steps, seed=0, observation=None, scenario_name="circle_crossing", model="v1", **imitation):
    torch.manual_seed(seed)
    scenario = scenario_config(scenario_name, humans=2, crowd_reacts=True)
    if observation:
        scenario = dataclasses.replace(scenario, observation=dataclasses.replace(scenario.observation, **observation))
    config = PPOConfig(num_envs=4, rollout_steps=8, num_minibatches=2, update_epochs=2, seed=seed, learning_rate=3e-3)
    env = CoNavVectorEnv(scenario, config.num_envs, seed=seed)
    network = make_network_for(env, model, TINY)
    return ImitationTrainer(env, network, config, total_steps, out_dir, imitation=ImitationConfig(**imitation))


def test_the_network_moves_towards_the_teacher(tmp_path):
    trainer = make_imitation(tmp_path, total_steps=40 * 32, beta_decay_fraction=1.0)
    before = teacher_agreement(trainer, trainer.collect_rollout())
    trainer.train(progress=False)
    after = teacher_agreement(trainer, trainer.collect_rollout())
    assert after < 0.6 * before


def test_beta_falls_linearly_then_stays(tmp_path):
    trainer = make_imitation(tmp_path, total_steps=10 * 32, beta_start=1.0, beta_end=0.2, beta_decay_fraction=0.5)
    schedule = []
    for update in range(10):
        trainer.update = update
        schedule.append(trainer.beta)
    assert schedule[0] == 1.0
    assert schedule[5:] == [pytest.approx(0.2)] * 5
    assert all(a > b for a, b in zip(schedule[:6], schedule[1:6]))


def test_with_beta_one_the_rollout_executes_the_teacher(tmp_path):
    trainer = make_imitation(tmp_path, total_steps=32, beta_start=1.0, beta_end=1.0)
    batch = trainer.collect_rollout()
    assert torch.equal(batch["actions"], batch["labels"])


# With a contact weight, at 2 cm so that some steps of the tiny run count more; with the teacher
# behind the filter, whose gait-velocity estimate the trainer state must carry.
@pytest.mark.parametrize("weighting", [{}, {"contact_weight": 3.0, "contact_weight_distance_m": 0.02},
                                       {"teacher": "straight", "teacher_filter": True}],
                         ids=["plain", "contact_weight", "teacher_filter"])
def test_resume_is_identical_to_an_uninterrupted_run(tmp_path, weighting):
    straight = make_imitation(tmp_path / "a", total_steps=4 * 32, **weighting)
    straight.train(progress=False)
    first = make_imitation(tmp_path / "b", total_steps=4 * 32, **weighting)
    first.train(progress=False, stop_after_updates=2)
    resumed = make_imitation(tmp_path / "b", total_steps=4 * 32, **weighting)
    assert resumed.resume()
    resumed.train(progress=False)
    for (name, a), (_, b) in zip(straight.network.state_dict().items(), resumed.network.state_dict().items()):
        assert torch.equal(a, b), name


def test_bad_imitation_config():
    with pytest.raises(ValueError, match="teacher: must be one of"):
        ImitationConfig(teacher="oracle")
    with pytest.raises(Exception, match="beta_decay_fraction"):
        ImitationConfig(beta_decay_fraction=0.0)


def test_contact_weight_marks_the_steps_with_the_patient_away_from_the_handle(tmp_path):
    trainer = make_imitation(tmp_path, total_steps=32, contact_weight=9.0, contact_weight_distance_m=0.12)
    world = trainer.teacher.world
    world.patient_position[:] = world.handle_position()
    world.patient_position[1, 0] += 0.2  # this patient 0.2 m off the handle
    world.patient_position[2, 1] += 0.1  # this one within the distance
    assert trainer.sample_weight(torch.float32).tolist() == [1.0, 10.0, 1.0, 1.0]


def test_the_weighted_imitation_loss_on_a_hand_computed_example(tmp_path):
    trainer = make_imitation(tmp_path, total_steps=32, contact_weight=3.0)
    labels = torch.zeros(1, 2, 2)
    mean = torch.tensor([[[1.0, 0.0], [0.0, 2.0]]])  # squared errors 1 and 4
    batch = {"labels": labels, "label_weights": torch.tensor([[1.0, 4.0]]), "returns": torch.zeros(1, 2)}
    loss, diagnostics = trainer.minibatch_loss(batch, torch.tensor([0, 1]), mean, None, torch.zeros(1, 2))
    assert diagnostics["imitation_loss"] == pytest.approx((1 * 1 + 4 * 4) / 5)
    assert diagnostics["value_loss"] == 0.0
    assert loss.item() == pytest.approx(17 / 5)


def test_each_steps_weight_is_its_own_observations_distance(tmp_path):
    # Noise-free offsets: the observation's hands - handle is the distance the weight reads.
    trainer = make_imitation(tmp_path, total_steps=32, contact_weight=4.0, contact_weight_distance_m=0.02,
                             observation={"patient_offset": True, "patient_offset_noise_m": 0.0})
    batch = trainer.collect_rollout()
    distance = batch["obs"]["patient_offset"].norm(dim=-1)
    assert (distance > 0.02).any() and (distance <= 0.02).any()
    assert torch.equal(batch["label_weights"], 1.0 + 4.0 * (distance > 0.02).float())


def test_a_distance_the_episode_cannot_reach_is_refused(tmp_path):
    with pytest.raises(ValueError, match="contact_weight_distance_m: must be below the scenario's contact distance"):
        make_imitation(tmp_path, total_steps=32, contact_weight=1.0, contact_weight_distance_m=0.25)


def test_obstacle_weight_marks_the_steps_near_furniture(tmp_path):
    def trainer_in_the_ward(**imitation):
        return make_imitation(tmp_path, total_steps=32, scenario_name="ward_crossing", **imitation)

    # 1.5 m (rather than the default 0.6) so that a short rollout has steps on both sides.
    trainer = trainer_in_the_ward(obstacle_weight=5.0, obstacle_weight_distance_m=1.5, contact_weight=2.0)
    world = trainer.teacher.world
    weights = []
    for _ in range(8):
        d_o = world.distances()["d_o"]
        far = np.linalg.norm(world.hands_offset(), axis=-1) > 0.12
        weight = trainer.sample_weight(torch.float64)
        assert torch.equal(weight, torch.as_tensor(1.0 + 2.0 * far + 5.0 * (d_o < 1.5)))
        weights.append(weight)
        world.step(trainer.teacher(world.observe(np.arange(4), reset=False)))
    weights = torch.stack(weights)
    assert (weights >= 6.0).any() and (weights < 6.0).any()
    with pytest.raises(ValueError, match="obstacle_weight_distance_m: must exceed the scenario's static-collision distance"):
        trainer_in_the_ward(obstacle_weight=1.0, obstacle_weight_distance_m=0.3)
    with pytest.raises(ValueError, match="obstacle_weight: the scenario has no static obstacles"):
        make_imitation(tmp_path, total_steps=32, obstacle_weight=1.0)
    with pytest.raises(Exception, match="obstacle_weight"):
        ImitationConfig(obstacle_weight=-1.0)


def test_a_filtered_teacher_labels_the_filtered_command(tmp_path):
    from conav_drake.control.safety_filter import SafetyFilterConfig, speed_cap
    from conav_drake.control.world_adapter import stateless_filter_layer
    from conav_drake.world.policies import make_policy

    trainer = make_imitation(tmp_path, total_steps=32, teacher="straight", teacher_filter=True, beta_start=1.0, beta_end=1.0)
    world = trainer.world
    raw = make_policy("straight", world)
    # A person 1 m from robot 0's centre: 0.08 m from its disc, within the speed table's 1.2 m.
    world.human_position[0, 0] = world.robot_position[0] + np.array([1.0, 0.0])
    world.human_velocity[0] = 0.0
    observation = world.observe(np.arange(4), reset=False)
    wanted = raw(observation)
    expected = stateless_filter_layer(world, SafetyFilterConfig.for_scenario(world.config))(observation, wanted)
    labelled = trainer.teacher(observation)
    np.testing.assert_array_equal(labelled, expected)
    assert np.linalg.norm(wanted[0]) == pytest.approx(1.0)
    assert np.linalg.norm(labelled[0]) <= speed_cap(1.0, SafetyFilterConfig().speed_limits, 0.08) + 1e-4
    # The rollout's labels are what the filtered teacher commanded and (beta 1) what the world executed.
    batch = trainer.collect_rollout()
    assert torch.equal(batch["actions"], batch["labels"])
    assert (batch["labels"].norm(dim=-1) < 0.999).any()


def test_a_filtered_teacher_needs_the_gait_velocity_and_a_resume_keeps_the_choice(tmp_path):
    from conav_drake.config import ConfigError

    with pytest.raises(ValueError, match="teacher_filter: the filter reads the gait velocity"):
        make_imitation(tmp_path / "dsrnn", total_steps=32, model="dsrnn", teacher="straight", teacher_filter=True)
    # A trainer state from before the option (its settings lack it: the run had it off).
    plain = make_imitation(tmp_path / "run", total_steps=2 * 32, teacher="straight")
    plain.train(progress=False, stop_after_updates=1)
    state = torch.load(plain.resume_path, weights_only=True)
    del state["settings"]["imitation"]["teacher_filter"]
    torch.save(state, plain.resume_path)
    filtered = make_imitation(tmp_path / "run", total_steps=2 * 32, teacher="straight", teacher_filter=True)
    with pytest.raises(ConfigError, match="started with imitation.teacher_filter = False, not True"):
        filtered.resume()
    # A state from before the settings were recorded at all (session 10) lacks the filter's memory.
    del state["settings"]
    torch.save(state, plain.resume_path)
    with pytest.raises(ConfigError, match="was started without --teacher-filter"):
        filtered.resume()
