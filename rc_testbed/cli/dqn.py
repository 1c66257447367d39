"""`rc-testbed dqn train|play|compare`: DQN obstacle avoidance in arena/obstacle_avoid."""

from __future__ import annotations

import json

from rc_testbed.cli import validate

ARENA_HELP = (
    "arena/obstacle_avoid keywords every policy drives in, e.g. '{\"rangefinder_beam_deg\": 30}' "
    "(default: the ones the checkpoints were trained in, the task's defaults for 'rule' and 'random')"
)
NETWORK_HELP = (
    "the network of each checkpoint that drives: target (the Polyak-averaged weights) or online "
    "(the latest); default: the one its config names (greedy_network; runs saved before it: online)"
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "dqn", help="DQN obstacle avoidance with three distance sensors (train, play, compare, sweep)"
    )
    sub = p.add_subparsers(dest="dqn_command", metavar="ACTION")

    t = sub.add_parser("train", help="train a DQN agent; writes CSV logs, plots, config.json and checkpoints")
    t.add_argument("--out", required=True, help="run directory")
    t.add_argument("--frames", type=int, default=200_000, help="training frames (40 ms control steps)")
    t.add_argument("--hidden", type=int, nargs="+", default=[256, 256], help="hidden layer sizes")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--envs", type=int, default=8, help="arena copies stepped together")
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
    pl.add_argument("--arena", metavar="JSON", help=ARENA_HELP)
    pl.add_argument("--network", choices=["target", "online"], help=NETWORK_HELP)
    pl.set_defaults(func=_play)

    c = sub.add_parser("compare", help="distance before a crash: DQN vs random vs rule, same seeds, IQM with CIs")
    c.add_argument(
        "--policy",
        nargs="+",
        help="checkpoint(s) (.pt), one per training seed (scored together); omit to compare the baselines only",
    )
    c.add_argument(
        "--episodes", type=int, default=100, help="episodes per policy, the sweep's held-out ones by default"
    )
    c.add_argument("--seed", type=int, default=20_000, help="first episode seed")
    c.add_argument("--time-limit", type=float, default=30.0, help="seconds per episode (distance is censored there)")
    c.add_argument(
        "--privileged",
        action="store_true",
        help="also score a planner that sees every obstacle's true state (a ceiling for these actions; "
        "about 4 ms a step)",
    )
    c.add_argument(
        "--rule-every",
        type=int,
        nargs="+",
        default=[],
        metavar="K",
        help="also score the rule deciding every K control steps and holding its action between (rows "
        "rule_every_K; the agents decide every 2 by default); the verdict stays against the rule deciding every step",
    )
    c.add_argument("--arena", metavar="JSON", help=ARENA_HELP)
    c.add_argument("--network", choices=["target", "online"], help=NETWORK_HELP)
    c.add_argument("--json", help="also write the scores (IQMs, CIs, per-episode records) here")
    c.add_argument("--markdown", help="also write the results table (markdown) here")
    c.set_defaults(func=_compare)

    w = sub.add_parser(
        "sweep", help="train one run per seed, score each with the baselines on held-out episodes (IQM, CIs)"
    )
    w.add_argument("--out", required=True, help="sweep directory (resumable: finished seeds are skipped)")
    w.add_argument("--seeds", type=int, default=5, help="training seeds")
    w.add_argument("--first-seed", type=int, default=0)
    w.add_argument("--workers", type=int, default=2, help="training processes at a time")
    w.add_argument("--frames", type=int, default=200_000, help="training frames per seed")
    w.add_argument(
        "--checkpoint",
        choices=["final", "best"],
        default="final",
        help="score final.pt, or the best checkpoint on validation episodes (disjoint from the held-out ones)",
    )
    w.add_argument("--episodes", type=int, default=100, help="held-out episodes")
    w.add_argument("--seed", type=int, default=20_000, help="first held-out episode seed")
    w.add_argument("--validation-episodes", type=int, default=10)
    w.add_argument("--validation-seed", type=int, default=30_000, help="first validation episode seed")
    w.add_argument("--time-limit", type=float, default=30.0, help="seconds per scored episode")
    w.add_argument("--set", nargs="*", default=[], metavar="KEY=JSON", help="DQNConfig fields for every seed")
    w.set_defaults(func=_sweep)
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

    from rc_testbed.dqn import DQNConfig, train

    fixed = {"frames": "--frames", "hidden": "--hidden", "seed": "--seed", "n_envs": "--envs"}
    extra, task_kwargs = _dqn_settings(extra, fixed)
    if args.noise:
        task_kwargs["rangefinder_noise_m"] = args.noise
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
        load_policy(policy_spec, args.network),
        args.episodes,
        args.seed,
        video=args.video,
        camera=args.camera,
        size=args.size,
        time_limit_s=args.time_limit,
        task_kwargs=_arena_option(args.arena),
    )
    for r in results:
        print(f"seed {r.seed}: {r.distance_m:7.2f} m in {r.steps * CONTROL_TIMESTEP_S:5.1f} s, {r.status}")
    if args.video:
        print(f"video: {args.video}")
    return 0


def _compare(args) -> int:
    _check_episodes(args)
    for spec in args.policy or []:
        _check_policy(spec, baselines=False)
    for every in args.rule_every:
        validate.int_range("--rule-every", every, 1, 1_000)
    for flag, path in (("--json", args.json), ("--markdown", args.markdown)):
        if path:
            validate.output_file(flag, path)
    from rc_testbed.dqn.baselines import HeldRule, RandomPolicy, rule_action
    from rc_testbed.dqn.play import load_policy
    from rc_testbed.dqn.report import build_results, markdown_table, score_runs

    arena = _arena_option(args.arena)
    runs: dict = {}
    if args.policy:
        runs["dqn"] = [load_policy(spec, args.network) for spec in args.policy]
    if arena is None:
        arena = _common_arena(args.policy or [], runs.get("dqn", []))
    runs["random"] = [RandomPolicy()]
    runs["rule"] = [rule_action]
    labels = {"dqn": list(args.policy or []), "random": ["random"], "rule": ["rule"]}
    for every in dict.fromkeys(args.rule_every):
        runs[f"rule_every_{every}"] = [HeldRule(every)]
        labels[f"rule_every_{every}"] = [f"rule, deciding every {every} control steps"]
    if args.privileged:
        from rc_testbed.dqn.privileged import PrivilegedPlanner

        runs["privileged"] = [PrivilegedPlanner()]
        labels["privileged"] = ["privileged planner (true obstacle states)"]
    seeds = range(args.seed, args.seed + args.episodes)
    rows = score_runs(runs, seeds, task_kwargs=arena, time_limit_s=args.time_limit)
    results = build_results(rows, labels)
    results["settings"] = {
        "heldout_seeds": [seeds.start, seeds.stop - 1],
        "time_limit_s": args.time_limit,
        "task_kwargs": arena,
    }
    header = f"arena/obstacle_avoid, seeds {args.seed}..{args.seed + args.episodes - 1}, {args.time_limit:g} s limit"
    if arena:
        header += f", arena {json.dumps(arena, sort_keys=True)}"
    table = markdown_table(results, header)
    print(table)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(results, handle, indent=2)
    if args.markdown:
        with open(args.markdown, "w") as handle:
            handle.write(table)
    return 0


def _sweep(args) -> int:
    from rc_testbed.errors import ArgumentError

    validate.int_range("--seeds", args.seeds, 1, 1000)
    validate.seed("--first-seed", args.first_seed, validate.SEED_MAX - args.seeds + 1)
    validate.int_range("--workers", args.workers, 1, 64)
    validate.int_range("--frames", args.frames, 1)
    _check_episodes(args)
    validate.int_range("--validation-episodes", args.validation_episodes, 1, 100_000)
    validate.seed("--validation-seed", args.validation_seed, validate.SEED_MAX - args.validation_episodes + 1)
    out = validate.output_dir("--out", args.out)
    extra = _parse_set(args.set)

    from rc_testbed.dqn import DQNConfig
    from rc_testbed.dqn.sweep import SweepConfig, SweepMismatch, run_sweep

    extra, task_kwargs = _dqn_settings(extra, {"frames": "--frames", "seed": "--first-seed"})
    try:
        sweep = SweepConfig(
            seeds=args.seeds,
            first_seed=args.first_seed,
            workers=args.workers,
            checkpoint=args.checkpoint,
            episodes=args.episodes,
            episode_seed=args.seed,
            validation_episodes=args.validation_episodes,
            validation_seed=args.validation_seed,
            time_limit_s=args.time_limit,
            dqn=DQNConfig(frames=args.frames, task_kwargs=task_kwargs, **extra),
        )
    except (TypeError, ValueError) as err:
        raise ArgumentError(f"dqn sweep: {err}") from None
    try:
        run_sweep(sweep, out)
    except SweepMismatch as err:
        raise ArgumentError(f"--out {err}") from None
    return 0


def _dqn_settings(extra: dict, fixed: dict[str, str]) -> tuple[dict, dict]:
    """(--set fields, task keywords) for a DQNConfig; `fixed` maps fields to the flag that sets them.

    --set task_kwargs adds to the default task keywords (no survival bonus), e.g.
    task_kwargs='{"end_on_crash": false}' for the recovery-by-reversing variant.
    """
    import dataclasses

    from rc_testbed.dqn import DQNConfig
    from rc_testbed.errors import ArgumentError

    fields = {f.name for f in dataclasses.fields(DQNConfig)}
    for key in extra:
        if key in fixed:
            raise ArgumentError(f"--set {key}=...: set it with {fixed[key]}")
        if key not in fields:
            raise ArgumentError(
                f"--set {key}=...: DQNConfig has no field {key!r}; valid fields are {sorted(fields - set(fixed))}"
            )
    extra = dict(extra)
    added = extra.pop("task_kwargs", {})
    if not isinstance(added, dict):
        raise ArgumentError("--set task_kwargs=...: give a JSON object, e.g. task_kwargs='{\"end_on_crash\": false}'")
    return extra, {**DQNConfig().task_kwargs, **added}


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


def _arena_option(text: str | None) -> dict | None:
    """`--arena JSON` as task keywords (None when not given); one-line errors."""
    from rc_testbed.errors import ArgumentError

    if text is None:
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, dict):
        raise ArgumentError(f"--arena {text!r}: give a JSON object, e.g. '{{\"rangefinder_beam_deg\": 30}}'")
    from rc_testbed.dqn.env import make_env

    try:
        make_env(0, value).close()  # unknown keywords and bad values fail here, in one line
    except (TypeError, ValueError) as err:
        raise ArgumentError(f"--arena: {err}") from None
    return value


SCORING_SETS = ("time_limit_s", "end_on_crash", "survival_bonus", "distance_per_m", "crash_penalty")


def _common_arena(specs: list[str], policies: list) -> dict | None:
    """The arena keywords the checkpoints were trained in; one-line error when they differ."""
    from rc_testbed.errors import ArgumentError

    arenas = [policy.task_kwargs for policy in policies]
    # Scoring sets its own time limit and crash rule, and the reward weights do not move the car.
    driven = [{k: v for k, v in arena.items() if k not in SCORING_SETS} for arena in arenas]
    if any(arena != driven[0] for arena in driven):
        differ = ", ".join(f"{spec}: {json.dumps(a, sort_keys=True)}" for spec, a in zip(specs, arenas))
        raise ArgumentError(
            f"--policy: the checkpoints were trained in different arenas ({differ}); "
            "compare them separately or give --arena to drive all in one"
        )
    return arenas[0] if arenas else None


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
