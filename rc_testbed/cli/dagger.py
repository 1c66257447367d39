"""`rc-testbed dagger`: append one DAgger round (the learner drives, the expert labels) to a dataset."""

from __future__ import annotations

from rc_testbed.cli import validate
from rc_testbed.cli.options import (
    add_backend_options,
    add_interface_options,
    backend_from_args,
    latency_s,
    parse_task_kwargs,
)


def register(subparsers) -> None:
    from rc_testbed.collect.plan import PLANS

    p = subparsers.add_parser(
        "dagger",
        help="one DAgger round: a trained policy drives, the expert labels, episodes are appended to the dataset",
    )
    p.add_argument("--data", required=True, metavar="DIR", help="the dataset the policy was trained on")
    p.add_argument("--policy", required=True, metavar="CKPT", help="checkpoint that drives (e.g. RUN/best.pt)")
    p.add_argument("--round", type=int, default=1, help="round number: rounds use disjoint episode indices")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--beta", type=float, default=0.3, help="probability per control step of executing the expert")
    p.add_argument(
        "--plan",
        default="overtake",
        choices=sorted(PLANS),
        help="which scenarios the policy drives (overtake: all four overtaking scenarios, laps included)",
    )
    p.add_argument("--episode-seconds", type=float, default=12.0)
    p.add_argument("--workers", type=int, default=1, help="worker processes (one per core), or Ray tasks at once")
    p.add_argument("--no-progress", action="store_true")
    add_interface_options(p)
    add_backend_options(p)
    # Unlike collect and evaluate, the default is the dataset's own interface.
    p.set_defaults(func=_main, profile=None)


def _main(args) -> int:
    from pathlib import Path

    from rc_testbed.collect.dagger import DaggerConfig, dagger_round
    from rc_testbed.data.episodes import EPISODES_PER_SOURCE, MAX_ROUNDS

    validate.int_range("--round", args.round, 1, MAX_ROUNDS)
    validate.int_range("--episodes", args.episodes, 1, EPISODES_PER_SOURCE)
    validate.fraction("--beta", args.beta)
    validate.positive("--episode-seconds", args.episode_seconds, unit=" (sim seconds)")
    validate.int_range("--workers", args.workers, 1, 256)
    backend = backend_from_args(args)
    latency_s(args.latency_ms)
    if Path(args.policy).is_file():  # a missing one is reported after the dataset, by dagger_round
        validate.policy_checkpoint("--policy", args.policy)
    config = validate.build(
        DaggerConfig,
        learner=args.policy,
        round=args.round,
        episodes=args.episodes,
        beta=args.beta,
        plan=args.plan,
        episode_seconds=args.episode_seconds,
        interface=args.profile,
        latency_ms=args.latency_ms,
        task_kwargs=parse_task_kwargs(args.task_kwargs),
    )
    stats = dagger_round(args.data, config, progress=not args.no_progress, backend=backend)
    print(
        f"DAgger round {config.round}: recorded {stats['episodes_recorded']} episodes "
        f"({stats['frames_recorded']} frames) in {stats['wall_s']:.0f} s, skipped {stats['episodes_skipped']} "
        f"finished; end statuses {stats['end_status']}. Next: rc-testbed train --data {args.data} ..."
    )
    return 0
