"""`rc-testbed dqn train|play|compare`: DQN obstacle avoidance in arena/obstacle_avoid."""

from __future__ import annotations

import json

from rc_testbed.cli import validate


def register(subparsers) -> None:
    p = subparsers.add_parser("dqn", help="DQN obstacle avoidance with three distance sensors (train, play, compare)")
    sub = p.add_subparsers(dest="dqn_command", metavar="ACTION")

    t = sub.add_parser("train", help="train a DQN agent; writes CSV logs, plots, config.json and checkpoints")
    t.add_argument("--out", required=True, help="run directory")
    t.add_argument("--frames", type=int, default=100_000, help="training frames (40 ms control steps)")
    t.add_argument("--hidden", type=int, nargs="+", default=[256, 256], help="hidden layer sizes")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--envs", type=int, default=4, help="arena copies stepped together")
    t.add_argument("--noise", type=float, default=0.0, help="rangefinder noise std (m)")
    t.add_argument(
        "--set", nargs="*", default=[], metavar="KEY=JSON", help="other DQNConfig fields, e.g. lr=1e-3 tau=0.005"
    )
    t.add_argument("--overwrite", action="store_true", help="replace a finished run in --out")
    t.set_defaults(func=_train)

    pl = sub.add_parser("play", help="drive a saved model; print distances, optionally write a video")
    pl.add_argument("--policy", required=True, help="checkpoint (.pt), or 'rule' / 'random'")
    pl.add_argument("--episodes", type=int, default=3)
    pl.add_argument("--seed", type=int, default=20_000, help="first episode seed")
    pl.add_argument("--video", help="write an mp4 of the episodes here")
    pl.add_argument("--camera", default="overhead", choices=["overhead", "chase"])
    pl.add_argument("--size", type=int, default=320, help="video side (px)")
    pl.add_argument("--time-limit", type=float, default=30.0, help="seconds per episode")
    pl.set_defaults(func=_play)

    c = sub.add_parser("compare", help="median distance before a crash: DQN vs random vs rule, same seeds")
    c.add_argument("--policy", help="checkpoint (.pt); omit to compare the baselines only")
    c.add_argument("--episodes", type=int, default=20)
    c.add_argument("--seed", type=int, default=20_000, help="first episode seed")
    c.add_argument("--time-limit", type=float, default=30.0, help="seconds per episode (distance is censored there)")
    c.add_argument("--json", help="also write the scores here")
    c.set_defaults(func=_compare)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


# What `dqn train` leaves in its folder; --overwrite removes them before training again.
DQN_RUN_FILES = ("config.json", "summary.json", "*.csv", "*.pt", "*.png")


def _train(args) -> int:
    from rc_testbed.errors import ArgumentError

    validate.int_range("--frames", args.frames, 1)
    for size in args.hidden:
        validate.int_range("--hidden", size, 1, 65_536)
    validate.seed("--seed", args.seed)
    validate.int_range("--envs", args.envs, 1, 256)
    validate.non_negative("--noise", args.noise, unit=" (m)")
    extra = _parse_set(args.set)
    out = validate.output_dir("--out", args.out)
    replaced = validate.refuse_finished_output("--out", out, DQN_RUN_FILES, "a DQN run", args.overwrite)

    import dataclasses

    from rc_testbed.dqn import DQNConfig, train

    fixed = {"frames": "--frames", "hidden": "--hidden", "seed": "--seed", "n_envs": "--envs", "task_kwargs": "--noise"}
    fields = {f.name for f in dataclasses.fields(DQNConfig)}
    for key in extra:
        if key in fixed:
            raise ArgumentError(f"--set {key}=...: set it with {fixed[key]}")
        if key not in fields:
            raise ArgumentError(
                f"--set {key}=...: DQNConfig has no field {key!r}; valid fields are {sorted(fields - set(fixed))}"
            )
    task_kwargs = {"rangefinder_noise_m": args.noise} if args.noise else {}
    try:
        config = DQNConfig(
            frames=args.frames,
            hidden=tuple(args.hidden),
            seed=args.seed,
            n_envs=args.envs,
            task_kwargs=task_kwargs,
            **extra,
        )
    except (TypeError, ValueError) as err:
        raise ArgumentError(f"--set: {err}") from None
    for path in replaced:  # the settings are good: now the old run may go
        path.unlink(missing_ok=True)
    summary = train(config, args.out)
    print(json.dumps(summary, indent=2))
    return 130 if summary["interrupted"] else 0


def _play(args) -> int:
    _check_episodes(args)
    validate.int_range("--size", args.size, 16, 4096)
    policy_spec = _check_policy(args.policy)
    if args.video:
        validate.output_file("--video", args.video)
    from rc_testbed.dqn.play import load_policy, play
    from rc_testbed.suite.base import CONTROL_TIMESTEP_S

    results = play(
        load_policy(policy_spec),
        args.episodes,
        args.seed,
        video=args.video,
        camera=args.camera,
        size=args.size,
        time_limit_s=args.time_limit,
    )
    for r in results:
        print(f"seed {r.seed}: {r.distance_m:7.2f} m in {r.steps * CONTROL_TIMESTEP_S:5.1f} s, {r.status}")
    if args.video:
        print(f"video: {args.video}")
    return 0


def _compare(args) -> int:
    _check_episodes(args)
    if args.policy:
        _check_policy(args.policy, baselines=False)
    if args.json:
        validate.output_file("--json", args.json)
    from rc_testbed.dqn.baselines import RandomPolicy, format_scores, rule_action, score_policies
    from rc_testbed.dqn.play import load_policy

    policies = {}
    if args.policy:
        policies["dqn"] = load_policy(args.policy)
    policies["random"] = RandomPolicy()
    policies["rule"] = rule_action
    seeds = range(args.seed, args.seed + args.episodes)
    scores = score_policies(policies, seeds, time_limit_s=args.time_limit)
    print(f"arena/obstacle_avoid, seeds {args.seed}..{args.seed + args.episodes - 1}, {args.time_limit:g} s limit")
    print(format_scores(scores))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(
                {
                    name: {
                        "median_m": s.median_m,
                        "crash_fraction": s.crash_fraction,
                        "distances_m": s.distances.tolist(),
                    }
                    for name, s in scores.items()
                },
                handle,
                indent=2,
            )
    return 0


def _parse_set(items: list[str]) -> dict:
    """`--set KEY=JSON ...` as a dict; one-line errors."""
    from rc_testbed.errors import ArgumentError

    extra = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ArgumentError(f"--set {item!r}: write KEY=JSON, e.g. lr=1e-3 or tau=0.005")
        try:
            extra[key] = json.loads(value)
        except json.JSONDecodeError:
            raise ArgumentError(
                f"--set {item!r}: {value!r} is not JSON (a number, true/false, null, or a quoted string)"
            ) from None
    return extra


def _check_episodes(args) -> None:
    validate.int_range("--episodes", args.episodes, 1, 100_000)
    validate.seed(
        "--seed",
        args.seed,
        validate.SEED_MAX - args.episodes + 1,
        f" so that all {args.episodes} episode seeds stay valid",
    )
    validate.positive("--time-limit", args.time_limit, high=3600.0, unit=" (seconds)")


def _check_policy(spec: str, baselines: bool = True) -> str:
    """'rule' / 'random' (where allowed), or a readable DQN checkpoint (loaded once to check it)."""
    from rc_testbed.errors import ArgumentError

    if baselines and spec in ("rule", "random"):
        return spec
    hint = ("give 'rule', 'random' or " if baselines else "give ") + "a checkpoint of `rc-testbed dqn train`"
    validate.input_file("--policy", spec, hint)
    from rc_testbed.dqn.agent import DQNAgent
    from rc_testbed.policy.checkpoint import CheckpointMismatch

    try:
        DQNAgent.load(spec)
    except CheckpointMismatch as err:
        raise ArgumentError(f"--policy {err}") from None
    return spec
