"""`conav train`: PPO training of a co-navigation policy on the fast world."""

from __future__ import annotations

import argparse
import dataclasses
import platform as host
from pathlib import Path

from conav_drake.commands import SHIPPED_HELP, humans, optional_yes, output_dir, seed
from conav_drake.config import ConfigError
from conav_drake.world.config import BASE_HELP, BASE_MODELS, SCENARIO_HELP


def flag_error(error: Exception, flags: dict[str, str], fallback: str | None = None) -> ConfigError:
    """A config error ("field: problem") restated for the command-line flag that set the field."""
    field, _, problem = str(error).partition(": ")
    if field in flags:
        return ConfigError(f"{flags[field]}: {problem}")
    return ConfigError(f"{fallback}: {error}" if fallback else str(error))


def checkpoint_argument(text: str) -> Path:
    """A checkpoint option's value: a shipped model's name, else a path."""
    from conav_drake.policy.shipped import SHIPPED_MODELS, shipped_checkpoint

    return shipped_checkpoint(text) if text in SHIPPED_MODELS else Path(text)


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train a V1/V2/DS-RNN policy with PPO on the fast world",
        description=(
            "Trains with recurrent PPO. Writes DIR/log.csv (one row per update: return, outcome "
            "rates, losses, entropy, fps), DIR/policy.safetensors and DIR/trainer_state.pt every "
            "--checkpoint-minutes and at the end; --resume continues from DIR's last checkpoint."
        ),
    )
    parser.add_argument("--model", choices=("v1", "v2", "dsrnn"), required=True)
    parser.add_argument("--scenario", default="circle_crossing", help=SCENARIO_HELP)
    parser.add_argument("--humans", type=humans, help="humans per episode (the most, with --humans-min)")
    parser.add_argument("--humans-min", type=int, help="draw the count per episode from U{min..humans}")
    parser.add_argument("--patient-model", choices=("coupled", "paper"), help="override the scenario's patient model")
    parser.add_argument("--crowd-reacts", choices=("yes", "no"),
                        help="override whether humans avoid the robot and patient (crowd.react_to_robot)")
    parser.add_argument("--base", choices=tuple(BASE_MODELS), help=BASE_HELP)
    parser.add_argument("--patient-velocity-noise", type=float, metavar="MPS",
                        help="override the observed gait velocity's noise std (observation.patient_velocity_noise_mps)")
    parser.add_argument("--goal-input", choices=("goal", "waypoint"),
                        help="override the robot node's goal (observation.goal_input): the goal, or the static map's waypoint")
    parser.add_argument("--goal-offset", choices=("yes", "no"),
                        help="override whether the robot node also gives g_r - p_r (observation.goal_offset)")
    parser.add_argument("--patient-offset", choices=("yes", "no"),
                        help="override whether the patient edge also reads hands - handle (observation.patient_offset)")
    parser.add_argument("--patient-path", choices=("attention", "attention_and_node"),
                        help="where V1/V2's patient edge goes: the attention only (default, the paper's) or also "
                        "straight into the node RNN (NetworkConfig.patient_path)")
    parser.add_argument("--steps", type=int, required=True, help="environment steps to train for")
    parser.add_argument("--out", type=output_dir, required=True, help="output directory")
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    start = parser.add_mutually_exclusive_group()
    start.add_argument("--init", type=checkpoint_argument,
                       help="start from this policy checkpoint's weights, a .safetensors path or a shipped model "
                            f"({SHIPPED_HELP}; a curriculum stage)")
    start.add_argument("--warm-start", type=checkpoint_argument, metavar="CHECKPOINT",
                       help="start from another architecture's checkpoint wherever the two agree, e.g. V2 from "
                       "a V1: new inputs get zero weights, new edges a fresh initialisation (checkpoint.warm_start); "
                       "a .safetensors path or a shipped model")
    parser.add_argument("--seed", type=seed, default=0)
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--learning-rate", type=float, default=3e-4)
    parser.add_argument("--epochs", type=int, default=5, help="PPO epochs per update")
    parser.add_argument("--entropy-coef", type=float,
                        help="weight of PPO's entropy bonus (DS-RNN's default 0.0; the policy's log-std is a "
                             "state-independent parameter, so the bonus acts on it alone; PPO only)")
    parser.add_argument("--checkpoint-minutes", type=float, default=5.0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--keep-checkpoints", action="store_true",
                        help="keep every checkpoint's policy in DIR/checkpoints/ (for evaluation-based selection)")
    parser.add_argument("--imitate", metavar="TEACHER",
                        help="imitation warm start (DAgger) from a scripted teacher, e.g. guide, instead of PPO")
    parser.add_argument("--beta-decay-fraction", type=float,
                        help="with --imitate: share of the steps over which the teacher's share of actions "
                        "falls to 0 (default 0.5)")
    parser.add_argument("--beta-start", type=float,
                        help="with --imitate: the teacher's share of actions at the start (default 1.0)")
    parser.add_argument("--contact-weight", type=float, metavar="W",
                        help="with --imitate: steps whose hands-handle distance exceeds --contact-weight-distance "
                        "count 1 + W times in the imitation loss (default 0: a plain mean)")
    parser.add_argument("--contact-weight-distance", type=float, metavar="M",
                        help="with --imitate: the distance for --contact-weight (default 0.12 m)")
    parser.add_argument("--obstacle-weight", type=float, metavar="W",
                        help="with --imitate, in scenes with furniture: steps with the robot closer than "
                             "--obstacle-weight-distance to it count 1 + W times in the loss (default W = 0)")
    parser.add_argument("--obstacle-weight-distance", type=float, metavar="M",
                        help="with --imitate: the distance for --obstacle-weight (default 0.6 m)")
    parser.add_argument("--teacher-filter", action="store_true", default=None,
                        help="with --imitate: the teacher's actions pass through the OSQP safety filter as "
                             "deployed (speed table included), so the student learns the layer's limits")
    parser.add_argument("--filter", action="store_true",
                        help="train with the OSQP safety filter in the loop (the world executes the filtered command)")
    parser.add_argument("--stop", action="store_true",
                        help="train with the safety stop in the loop (at 0.20 m, as the ablation's stop arm)")
    parser.add_argument("--layer-share", type=float, metavar="F",
                        help="with --filter/--stop: the layer is in front of this share of the environments "
                             "only (default 1); the rest execute the policy's own actions")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def _cpu_model() -> str:
    """The CPU's model name (Linux), for the training record."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return host.processor() or "unknown CPU"


def training_scenario(args):
    from conav_drake.policy.runner import scenario_for_variant
    from conav_drake.world.config import scenario_config

    crowd_reacts = optional_yes(args.crowd_reacts)
    scenario = scenario_config(args.scenario, humans=args.humans, patient_model=args.patient_model, crowd_reacts=crowd_reacts,
                               base=args.base)
    if not scenario.reward.contact_loss_ends_episode:
        # Going on after a loss pays -20 every step beyond the contact distance, and the training
        # log would count success the paper's way: an evaluation setting only.
        raise ConfigError("reward.contact_loss_ends_episode: false is for evaluation (conav evaluate "
                          "--contact-loss continues); train with true")
    if args.model == "dsrnn" and optional_yes(args.patient_offset):
        raise ConfigError("--patient-offset: variant 'dsrnn' has no patient edge to read it")
    if args.humans_min is not None:
        if args.humans is None:
            raise ConfigError("--humans-min needs --humans (the largest count)")
        scenario = dataclasses.replace(scenario, humans_min=args.humans_min)
    overrides = {"patient_velocity_noise_mps": args.patient_velocity_noise, "goal_input": args.goal_input,
                 "goal_offset": optional_yes(args.goal_offset), "patient_offset": optional_yes(args.patient_offset)}
    overrides = {key: value for key, value in overrides.items() if value is not None}
    scenario = dataclasses.replace(scenario, observation=dataclasses.replace(scenario.observation, **overrides))
    return scenario_for_variant(scenario, args.model)


def _ppo_config(args: argparse.Namespace):
    """The PPOConfig of the options; an error names the option typed."""
    from conav_drake.policy.ppo import PPOConfig

    ppo_flags = {"num_envs": "--num-envs", "learning_rate": "--learning-rate", "update_epochs": "--epochs",
                 "entropy_coef": "--entropy-coef", "torch_threads": "--threads", "checkpoint_every_s": "--checkpoint-minutes"}
    try:
        return PPOConfig(
            num_envs=args.num_envs,
            learning_rate=args.learning_rate,
            update_epochs=args.epochs,
            entropy_coef=0.0 if args.entropy_coef is None else args.entropy_coef,
            seed=args.seed,
            torch_threads=args.threads,
            checkpoint_every_s=60.0 * args.checkpoint_minutes,
            keep_checkpoints=args.keep_checkpoints,
        )
    except ConfigError as error:
        raise flag_error(error, ppo_flags) from None


def _training_env(args: argparse.Namespace, scenario, num_envs: int):
    """The vector env, with the safety layer in front of it (or of --layer-share of it) when asked."""
    from conav_drake.world.envs import CoNavVectorEnv

    if args.layer_share is not None and not (args.filter or args.stop):
        raise ConfigError("--layer-share: applies to --filter and --stop only")
    env = CoNavVectorEnv(scenario, num_envs, seed=args.seed)
    if args.filter or args.stop:
        from conav_drake.control.safety_filter import SafetyFilterConfig
        from conav_drake.control.safety_stop import stop_before_contact_loss
        from conav_drake.control.world_adapter import SafetyLayerEnv

        filter_config = SafetyFilterConfig.for_scenario(scenario) if args.filter else None
        stop_config = stop_before_contact_loss() if args.stop else None
        try:
            env = SafetyLayerEnv(env, filter_config, stop_config,
                                 layered_share=1.0 if args.layer_share is None else args.layer_share)
        except ConfigError as error:  # only the share's own errors are restated for the option
            raise flag_error(error, {"layered_share": "--layer-share"}) from None
    return env


def run(args: argparse.Namespace) -> int:
    import torch

    from conav_drake.config import to_dict
    from conav_drake.policy.network import parameter_breakdown
    from conav_drake.policy.ppo import PPOTrainer, make_network_for

    if args.steps <= 0:
        raise ConfigError(f"--steps: must be > 0, got {args.steps}")
    scenario = training_scenario(args)
    if args.imitate and args.entropy_coef not in (None, 0.0):  # 0.0, PPO's default, is in recorded commands
        raise ConfigError("--entropy-coef: applies to PPO only (--imitate trains on the teacher's actions)")
    if not args.checkpoint_minutes > 0:
        raise ConfigError(f"--checkpoint-minutes: must be > 0, got {args.checkpoint_minutes}")
    config = _ppo_config(args)
    torch.manual_seed(args.seed)
    env = _training_env(args, scenario, config.num_envs)
    if args.patient_path is None:
        network = make_network_for(env, args.model)
    else:
        try:
            network = make_network_for(env, args.model, {"patient_path": args.patient_path})
        except ConfigError as error:
            raise ConfigError(f"--patient-path: {error}") from None
    meta = {
        "command": "conav train " + " ".join(
            f"--{k.replace('_', '-')}" + ("" if v is True else f" {v}") for k, v in vars(args).items()
            if k not in ("func", "command", "resume", "no_progress") and v is not None and v is not False
        ),
        "model": args.model,
        "scenario": to_dict(scenario),
        "safety_layer": {"filter": bool(args.filter), "stop": bool(args.stop),
                         **(env.filter_layer.settings() if args.filter else {}),
                         **({"layered_share": env.layered_share} if args.filter or args.stop else {})},
        "machine": f"{_cpu_model()} ({host.machine()}), torch threads {args.threads}",
    }
    if args.init is not None:
        from conav_drake.policy.checkpoint import CheckpointError, load_weights_into
        from conav_drake.policy.runner import policy_variant, trained_observation

        try:
            init_meta = load_weights_into(network, args.init)
        except CheckpointError:
            # A network of the same variant reads a fixed observation layout: name the options that differ.
            given = dataclasses.asdict(scenario.observation)
            differing = {key: value for key, value in trained_observation(args.init).items() if given[key] != value}
            if differing and policy_variant(str(args.init)) == args.model:
                raise ConfigError(f"--init: {args.init} was trained with " + ", ".join(
                    f"observation.{key} = {value!r} (this run: {given[key]!r})" for key, value in differing.items())) from None
            raise
        meta["initialised_from"] = {"path": str(args.init), "training": init_meta.get("training", {})}
    if args.warm_start is not None:
        from conav_drake.policy.checkpoint import warm_start

        report = warm_start(network, args.warm_start)
        meta["warm_started_from"] = {key: report[key] for key in ("path", "widened", "new", "dropped", "training")}
    # ImitationConfig's field for each imitation option, so an error names the option typed.
    flags = {"--beta-decay-fraction": "beta_decay_fraction", "--beta-start": "beta_start",
             "--contact-weight": "contact_weight", "--contact-weight-distance": "contact_weight_distance_m",
             "--obstacle-weight": "obstacle_weight", "--obstacle-weight-distance": "obstacle_weight_distance_m",
             "--teacher-filter": "teacher_filter"}
    given = {flag: getattr(args, flag[2:].replace("-", "_")) for flag in flags}
    given = {flag: value for flag, value in given.items() if value is not None}
    if given and not args.imitate:
        raise ConfigError(f"{next(iter(given))}: applies to --imitate only")
    if args.imitate:
        from conav_drake.policy.imitation import ImitationConfig, ImitationTrainer

        try:
            imitation = ImitationConfig(teacher=args.imitate, **{flags[flag]: value for flag, value in given.items()})
            trainer = ImitationTrainer(env, network, config, args.steps, args.out, imitation=imitation, meta=meta)
        except ValueError as error:
            raise flag_error(error, {name: flag for flag, name in flags.items()}, "--imitate") from None
    else:
        trainer = PPOTrainer(env, network, config, total_steps=args.steps, out_dir=args.out, meta=meta)
    if args.resume and trainer.resume():
        if trainer.update > trainer.num_updates:
            raise ConfigError(f"--steps {args.steps:,}: the run in {args.out} has already trained "
                              f"{trainer.global_step:,} env steps; pass a larger --steps to continue it")
        print(f"resumed from {trainer.resume_path} at update {trainer.update}/{trainer.num_updates}")
        if args.init is not None or args.warm_start is not None:
            print("note: --init / --warm-start only start a fresh run; the resumed run's weights are its checkpoint's")
        if trainer.step_budget_note:
            print(trainer.step_budget_note)
    elif (args.out / "trainer_state.pt").exists():
        raise ConfigError(f"--out: {args.out} already holds a run; pass --resume to continue it or choose another directory")
    elif args.resume:
        print(f"--resume: no trainer state in {args.out} yet, so this is a fresh run")
    trained_steps = trainer.num_updates * trainer.steps_per_update
    if trained_steps != args.steps:
        print(f"--steps {args.steps:,}: trains {trained_steps:,} env steps, {trainer.num_updates} whole updates of "
              f"{trainer.steps_per_update} ({config.num_envs} envs x {config.rollout_steps} steps)")
    breakdown = parameter_breakdown(network)
    print(f"{args.model}: {breakdown.pop('total'):,} trainable parameters ("
          + ", ".join(f"{name} {count:,}" for name, count in breakdown.items()) + ")")
    trainer.train(progress=not args.no_progress)
    print(f"wrote {trainer.policy_path} ({trainer.global_step:,} env steps, {trainer.wall_time_s / 60:.1f} min)")
    return 0
