"""PPO on the fast world: exact resume, and learning on a tiny scenario."""

import numpy as np
import pytest
import torch

from conav_drake.control.safety_filter import SafetyFilterConfig
from conav_drake.control.safety_stop import stop_before_contact_loss
from conav_drake.control.world_adapter import SafetyLayerEnv
from conav_drake.policy.ppo import PPOConfig, PPOTrainer, make_network_for
from conav_drake.world.config import scenario_config
from conav_drake.world.envs import CoNavVectorEnv

TINY = {"edge_embedding_size": 8, "edge_rnn_size": 16, "attention_size": 8, "node_embedding_size": 8,
        "node_rnn_size": 16, "head_size": 16}


def make_trainer(out_dir, total_steps, variant="v1", humans=3, seed=0, safety_layer=False, **ppo):
    torch.manual_seed(seed)
    scenario = scenario_config("circle_crossing", humans=humans)
    config = PPOConfig(num_envs=4, rollout_steps=8, num_minibatches=2, update_epochs=2, seed=seed, **ppo)
    env = CoNavVectorEnv(scenario, config.num_envs, seed=seed)
    if safety_layer:
        env = SafetyLayerEnv(env, SafetyFilterConfig(), stop_before_contact_loss())
    network = make_network_for(env, variant, TINY)
    return PPOTrainer(env, network, config, total_steps=total_steps, out_dir=out_dir)


def test_a_state_saved_before_a_setting_existed_resumes(tmp_path):
    first = make_trainer(tmp_path, total_steps=2 * 32)
    first.train(progress=False, stop_after_updates=1)
    state = torch.load(first.resume_path, weights_only=True)
    del state["settings"]["network"]  # as saved before the network settings were recorded
    torch.save(state, first.resume_path)
    resumed = make_trainer(tmp_path, total_steps=2 * 32)
    assert resumed.resume() and resumed.update == 1


@pytest.mark.parametrize("safety_layer", [False, True], ids=["plain", "filter_and_stop_in_the_loop"])
def test_resume_is_identical_to_an_uninterrupted_run(tmp_path, safety_layer):
    straight = make_trainer(tmp_path / "a", total_steps=4 * 32, safety_layer=safety_layer)
    straight.train(progress=False)

    first = make_trainer(tmp_path / "b", total_steps=4 * 32, safety_layer=safety_layer)
    first.train(progress=False, stop_after_updates=2)  # stop half way, as if killed after a checkpoint
    resumed = make_trainer(tmp_path / "b", total_steps=4 * 32, seed=0, safety_layer=safety_layer)
    assert resumed.resume()
    assert resumed.update == 2
    resumed.train(progress=False)

    for (name, a), (_, b) in zip(straight.network.state_dict().items(), resumed.network.state_dict().items()):
        assert torch.equal(a, b), name
    log_a = (tmp_path / "a" / "log.csv").read_text().splitlines()
    log_b = (tmp_path / "b" / "log.csv").read_text().splitlines()
    assert len(log_a) == len(log_b) == 5  # header + 4 updates
    # Same episodes and returns logged (wall times differ).
    column = log_a[0].split(",").index("episode_return")
    assert [r.split(",")[column] for r in log_a[1:]] == [r.split(",")[column] for r in log_b[1:]]


def test_every_optimiser_step_sees_gradients_clipped_to_max_grad_norm(tmp_path):
    trainer = make_trainer(tmp_path, total_steps=2 * 32, max_grad_norm=1e-3)
    norms, step = [], trainer.optimizer.step

    def recording_step(*args, **kwargs):
        grads = [p.grad for p in trainer.network.parameters() if p.grad is not None]
        norms.append(float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads]))))
        return step(*args, **kwargs)

    trainer.optimizer.step = recording_step
    trainer.train(progress=False, stop_after_updates=1)
    assert len(norms) == 4  # 2 epochs x 2 minibatches
    assert max(norms) <= 1e-3 * (1 + 1e-4)
    assert min(norms) >= 1e-3 * (1 - 1e-4)  # every step at the cap: the raw gradients were larger


def test_corrupt_trainer_state_is_a_clear_error(tmp_path):
    trainer = make_trainer(tmp_path, total_steps=32)
    trainer.train(progress=False)
    trainer.resume_path.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="corrupt trainer state"):
        make_trainer(tmp_path, total_steps=32).resume()


def test_bad_ppo_config():
    with pytest.raises(ValueError, match="num_minibatches"):
        PPOConfig(num_envs=5, num_minibatches=2)
    for field, value in (("value_clip_coef", -0.2), ("max_grad_norm", 0.0), ("value_coef", -1.0), ("seed", -1)):
        with pytest.raises(ValueError, match=f"{field}: must be"):
            PPOConfig(**{field: value})
    assert PPOConfig(value_clip_coef=None).value_clip_coef is None
    with pytest.raises(ValueError, match="num_envs: env has"):
        env = CoNavVectorEnv(scenario_config("circle_crossing", humans=2), 3, seed=0)
        PPOTrainer(env, make_network_for(env, "v1", TINY), PPOConfig(num_envs=4), 100, "/tmp/unused")


def _deterministic_return(network, episodes: int = 16) -> float:
    """Mean return of the network's action mean over fixed episodes of the empty circle crossing."""
    from conav_drake.policy.runner import LearnedPolicy
    from conav_drake.world.world import CoNavWorld

    world = CoNavWorld(scenario_config("circle_crossing", humans=0), episodes, seed=123)
    policy = LearnedPolicy(network, episodes, 0)
    observation = world.reset(seed=123)
    total, running = np.zeros(episodes), np.ones(episodes, dtype=bool)
    while running.any():
        observation, reward, terminated, truncated, _ = world.step(policy(observation))
        total += reward * running
        running &= ~(terminated | truncated)
        policy.reset(terminated | truncated)
    return float(total.mean())


def test_training_improves_return_on_a_tiny_scenario(tmp_path):
    # No humans: the robot only has to learn to walk to the goal with the patient. The policy's
    # own mean action is scored on fixed episodes before and after (the training episodes'
    # returns carry the exploration noise: with ~1 episode per update their trend over 60 updates
    # went either way from seed to seed). 200 updates of 32 steps are chaotic: the same seed's
    # gain depends on the machine's float rounding. At learning rate 3e-3 it was 2.9-10.3 on
    # seeds 0-11 on one VM and -1.9-9.7 on seeds 0-5 on another (session 12); at 1e-3, on the
    # second, 5.9 / 7.0 / 6.9 / -1.8 / 8.3 / 4.5. So the median gain of three seeds is asserted.
    gains = []
    for seed in range(3):
        trainer = make_trainer(tmp_path / str(seed), total_steps=200 * 32, variant="dsrnn", humans=0, seed=seed,
                               learning_rate=1e-3)
        before = _deterministic_return(trainer.network)
        rows = trainer.train(progress=False)
        assert len(rows) == 200 and np.isfinite([r["episode_return"] for r in rows]).any()
        gains.append(_deterministic_return(trainer.network) - before)
    assert np.median(gains) > 1.0, gains


def test_the_train_and_evaluate_commands_report_bad_checkpoints_and_changed_resumes_in_one_line(tmp_path, capsys):
    from conav_drake.cli import main

    run = ["train", "--model", "v1", "--scenario", "circle_crossing", "--humans", "2", "--num-envs", "2",
           "--out", str(tmp_path / "run"), "--no-progress"]
    assert main([*run, "--steps", "64"]) == 0
    printed = capsys.readouterr().out
    assert "--steps 64: trains 60 env steps, 1 whole updates of 60" in printed
    assert "trainable parameters (spatial_edge" in printed  # the per-block breakdown
    for changed, message in ((["--humans", "3"], "started with scenario.humans = 2, not 3"),
                             (["--model", "dsrnn"], "started with model = 'v1', not 'dsrnn'"),
                             (["--seed", "1"], "started with ppo.seed = 0, not 1"),
                             (["--learning-rate", "0.01"], "started with ppo.learning_rate = 0.0003, not 0.01"),
                             (["--patient-path", "attention_and_node"],
                              "started with network.patient_path = 'attention', not 'attention_and_node'"),
                             (["--base", "plant"],
                              "started with scenario.robot.max_acceleration_mps2 = None, not 6.58")):
        argv = [*run, "--steps", "64", "--resume", *changed]
        assert main(argv) == 2, changed
        assert message in capsys.readouterr().err
    assert main([*run, "--steps", "128", "--resume"]) == 0  # a larger budget continues, with a note
    assert "the learning rate's linear decay now spans the new budget" in capsys.readouterr().out
    assert main([*run, "--steps", "64", "--resume"]) == 2  # a smaller one than already trained does not
    assert "--steps 64: the run in" in capsys.readouterr().err
    for flags, message in ((["--epochs", "0"], "--epochs: must be a positive integer, got 0"),
                           (["--checkpoint-minutes", "-1"], "--checkpoint-minutes: must be > 0, got -1.0"),
                           (["--num-envs", "100000"], "--num-envs: must be in [1, 4096], got 100000"),
                           (["--imitate", "guide", "--entropy-coef", "0.01"], "--entropy-coef: applies to PPO only"),
                           (["--imitate", "guide", "--entropy-coef", "0", "--num-envs", "1"],  # 0.0: recorded commands
                            "--num-envs: must be a multiple of num_minibatches (2), got 1"),
                           (["--model", "dsrnn", "--patient-offset", "yes"],
                            "--patient-offset: variant 'dsrnn' has no patient edge"),
                           (["--init", "v1"], "was trained with observation.goal_offset = True (this run: False)")):
        assert main([*run[:-3], "--out", str(tmp_path / "bad"), "--steps", "64", *flags]) == 2, flags
        assert message in capsys.readouterr().err

    from conav_drake.policy.checkpoint import read_metadata

    assert main([*run[:-3], "--out", str(tmp_path / "shipped"), "--steps", "64", "--init", "v1_ppo", "--no-progress"]) == 0
    from conav_drake.policy.shipped import shipped_checkpoint

    initialised_from = read_metadata(tmp_path / "shipped" / "policy.safetensors")["training"]["initialised_from"]
    assert initialised_from["path"] == str(shipped_checkpoint("v1_ppo"))
    assert main([*run[:-3], "--out", str(tmp_path / "bonus"), "--steps", "64", "--entropy-coef", "0.01", "--no-progress"]) == 0
    assert read_metadata(tmp_path / "bonus" / "policy.safetensors")["training"]["ppo"]["entropy_coef"] == 0.01
    assert main([*run[:-3], "--out", str(tmp_path / "bad"), "--steps", "64", "--entropy-coef", "-1"]) == 2
    assert "--entropy-coef: must be in [0.0, 1.0], got -1.0" in capsys.readouterr().err
    assert main([*run[:-3], "--out", str(tmp_path / "bad"), "--steps", "64", "--model", "dsrnn",
                 "--patient-path", "attention_and_node"]) == 2
    assert "--patient-path: patient_path: variant 'dsrnn' has no patient edge" in capsys.readouterr().err
    going_on = tmp_path / "going_on.yaml"  # the paper's counting is an evaluation setting
    going_on.write_text("kind: circle_crossing\nreward: {contact_loss_ends_episode: false}\n")
    assert main([*run[:-3], "--scenario", str(going_on), "--out", str(tmp_path / "bad"), "--steps", "64"]) == 2
    assert "reward.contact_loss_ends_episode: false is for evaluation" in capsys.readouterr().err
    assert main([*run[:-3], "--out", str(tmp_path / "bad"), "--steps", "64", "--contact-weight", "5"]) == 2
    assert "--contact-weight: applies to --imitate only" in capsys.readouterr().err
    assert main([*run[:-3], "--out", str(tmp_path / "bad"), "--steps", "64", "--teacher-filter"]) == 2
    assert "--teacher-filter: applies to --imitate only" in capsys.readouterr().err
    weighted = [*run[:-3], "--out", str(tmp_path / "weighted"), "--steps", "64", "--imitate", "guide", "--no-progress"]
    assert main([*weighted, "--contact-weight", "-5"]) == 2
    assert "--contact-weight: must be in [0.0, 10000.0], got -5.0" in capsys.readouterr().err
    assert main([*weighted, "--contact-weight", "5", "--contact-weight-distance", "0.3"]) == 2
    assert "--contact-weight-distance: must be below the scenario's contact distance" \
        in capsys.readouterr().err
    assert main([*weighted, "--obstacle-weight", "5"]) == 2
    assert "--obstacle-weight: the scenario has no static obstacles" in capsys.readouterr().err
    assert main([*weighted, "--contact-weight", "5", "--beta-start", "0.5"]) == 0
    recorded = read_metadata(tmp_path / "weighted" / "policy.safetensors")["training"]["imitation"]
    assert (recorded["contact_weight"], recorded["beta_start"]) == (5.0, 0.5)
    assert recorded["teacher_filter"] is False
    filtered = [*run[:-3], "--out", str(tmp_path / "filtered"), "--steps", "64", "--imitate", "straight", "--no-progress"]
    assert main([*filtered, "--teacher-filter"]) == 0
    training = read_metadata(tmp_path / "filtered" / "policy.safetensors")["training"]
    assert training["imitation"]["teacher_filter"] is True and "--teacher-filter" in training["command"]

    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(b"not a checkpoint")
    assert main(["evaluate", "--policy", str(garbage), "--scenario", "circle_crossing", "--episodes", "1"]) == 2
    assert "not a readable safetensors file" in capsys.readouterr().err
    assert main([*run[:-3], "--out", str(tmp_path / "other"), "--steps", "64", "--init", "models/policies/v2.safetensors"]) == 2
    assert "architecture mismatch" in capsys.readouterr().err
    # --warm-start: V2 from the V1 just trained; a checkpoint that does not fit is one line.
    warm = [*run[:-3], "--model", "v2", "--scenario", "ward_crossing", "--steps", "64", "--no-progress"]
    assert main([*warm, "--out", str(tmp_path / "warm"), "--warm-start", str(tmp_path / "run" / "policy.safetensors")]) == 0
    recorded = read_metadata(tmp_path / "warm" / "policy.safetensors")["training"]["warm_started_from"]
    assert recorded["widened"] == ["node.weight_ih"] and "lidar_edge.rnn.weight_ih" in recorded["new"]
    patient_node = tmp_path / "patient_node"
    assert main([*run[:-3], "--out", str(patient_node), "--steps", "64", "--patient-path", "attention_and_node"]) == 0
    capsys.readouterr()
    assert main([*warm, "--out", str(tmp_path / "bad_warm"), "--warm-start", str(patient_node / "policy.safetensors")]) == 2
    assert "parameter node.weight_ih (inputs ['attention', 'robot_node', 'patient']" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="2"):
        main([*warm, "--out", str(tmp_path / "bad_warm"), "--warm-start", "x.safetensors", "--init", "y"])
    assert "not allowed with argument" in capsys.readouterr().err
    (tmp_path / "run" / "trainer_state.pt").write_bytes(b"damaged")
    assert main([*run, "--steps", "64", "--resume"]) == 2
    message = capsys.readouterr().err
    assert "cannot resume from a corrupt trainer state" in message and "move or delete it" in message
    assert len(message.strip().splitlines()) == 1 and "weights_only" not in message  # not torch's advice


def test_a_resume_compares_what_an_older_state_did_not_record_with_the_default_it_ran(tmp_path, capsys):
    from conav_drake.cli import main

    run = ["train", "--model", "v1", "--humans", "2", "--num-envs", "2", "--steps", "64", "--no-progress"]

    def forget(out, *path):  # the state as saved before the setting at `path` existed
        state_path = out / "trainer_state.pt"
        state = torch.load(state_path, weights_only=True)
        node = state["settings"]
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
        torch.save(state, state_path)

    timed = [*run, "--scenario", "configs/scenarios/circle_crossing_time_cost.yaml", "--out", str(tmp_path / "timed")]
    assert main(timed) == 0
    forget(tmp_path / "timed", "scenario", "reward", "time_cost_per_step")
    assert main([*timed, "--resume"]) == 2  # that run had no time cost (0, the default)
    assert "started with scenario.reward.time_cost_per_step = 0.0, not 0.05" in capsys.readouterr().err

    layered = [*run, "--scenario", "circle_crossing", "--filter", "--stop", "--out", str(tmp_path / "layered")]
    assert main([*layered, "--layer-share", "0.5"]) == 0
    forget(tmp_path / "layered", "safety_layer", "layered_share")
    assert main([*layered, "--layer-share", "0.5", "--resume"]) == 2  # that run layered every env
    assert "started with safety_layer.layered_share = 1.0, not 0.5" in capsys.readouterr().err
    assert main([*layered, "--resume"]) == 0
