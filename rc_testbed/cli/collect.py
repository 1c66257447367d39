"""`rc-testbed collect`: record the scripted expert's fisheye dataset."""

from __future__ import annotations

from rc_testbed.cli import validate
from rc_testbed.cli.options import (
    add_backend_options,
    add_interface_options,
    backend_from_args,
    check_task_kwargs,
    latency_s,
    parse_task_kwargs,
)


def register(subparsers) -> None:
    from rc_testbed.collect.plan import PLANS

    p = subparsers.add_parser("collect", help="record a dataset of the scripted expert (both cars' fisheyes at 25 Hz)")
    p.add_argument("--out", required=True, help="dataset folder (resumes if it exists)")
    p.add_argument("--episodes", type=int, default=24)
    p.add_argument("--episode-seconds", type=float, default=30.0, help="sim seconds per episode")
    p.add_argument("--seed", type=int, default=0, help="base seed (0-99); evaluation seeds never overlap")
    p.add_argument("--workers", type=int, default=1, help="worker processes (one per core), or Ray tasks at once")
    p.add_argument("--plan", default="paper", choices=sorted(PLANS), help="session plan (composition)")
    p.add_argument("--image-size", type=int, default=160)
    p.add_argument(
        "--no-randomize",
        action="store_true",
        help="no domain randomisation (on by default: light, floor, camera mount, grip, mass, actuators; "
        'one group: --task-kwargs \'{"randomization": "camera"}\')',
    )
    p.add_argument(
        "--demo-noise",
        type=float,
        default=0.0,
        metavar="STD",
        help="DART-style noise on the executed steering of every demonstration but the recovery "
        "sessions (throttle gets half); the labels stay clean. Default 0",
    )
    add_interface_options(p)
    add_backend_options(p)
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed.collect.episode import CollectConfig
    from rc_testbed.collect.plan import get_plan
    from rc_testbed.collect.runner import collect, composition
    from rc_testbed.data import format_summary, open_dataset, summarize

    _check_numbers(args)
    backend = backend_from_args(args)
    task_kwargs = parse_task_kwargs(args.task_kwargs)
    latency_s(args.latency_ms)
    config = validate.build(
        CollectConfig,
        plan=args.plan,
        episodes=args.episodes,
        episode_seconds=args.episode_seconds,
        seed=args.seed,
        image_size=args.image_size,
        randomization=not args.no_randomize,
        interface=args.profile,
        latency_ms=args.latency_ms,
        task_kwargs=task_kwargs,
        demo_noise_std=args.demo_noise,
    )
    check_task_kwargs(
        "track", sorted({item.task for item in get_plan(args.plan)}), {**task_kwargs, **config.interface_kwargs()}
    )
    validate.output_dir("--out", args.out)
    stats = collect(args.out, config, progress=not args.no_progress, backend=backend)
    if stats["episodes_recorded"]:
        rate = stats["frames_recorded"] / stats["wall_s"]
        print(
            f"recorded {stats['episodes_recorded']} episodes ({stats['frames_recorded']} frames) in "
            f"{stats['wall_s']:.0f} s: {rate:.1f} frames/s, real-time factor {stats['sim_s'] / stats['wall_s']:.2f}; "
            f"skipped {stats['episodes_skipped']} finished; end statuses {stats['end_status']}"
        )
    else:
        print(f"nothing to record: all {config.episodes} episodes are already in {args.out}")
    print(format_summary(summarize(args.out)))
    dataset = open_dataset(args.out, load_images=False)
    shares = composition(dataset)
    print(
        "recorded (gated) frames by session kind: "
        + ", ".join(f"{kind} {share:.0%}" for kind, share in shares.items())
        + "  (paper: overtake 50%, recovery 25%, laps 25%)"
    )
    return 0


MAX_IMAGE_SIZE = 1024  # px; the paper's fisheye is 160


def _check_numbers(args) -> None:
    from rc_testbed.data.episodes import EPISODES_PER_SOURCE, MAX_BASE_SEED, MAX_COLLECTION_SEED

    # Episode indices and seeds (data.episodes): a collection holds up to EPISODES_PER_SOURCE
    # episodes, seeded apart from the held-out evaluation seeds.
    validate.int_range("--episodes", args.episodes, 1, EPISODES_PER_SOURCE)
    validate.positive("--episode-seconds", args.episode_seconds, unit=" (sim seconds)")
    validate.int_range("--workers", args.workers, 1, 256)
    validate.seed(
        "--seed",
        args.seed,
        MAX_BASE_SEED,
        f" (episode seeds stay apart from the held-out evaluation seeds, {MAX_COLLECTION_SEED}+)",
    )
    validate.int_range("--image-size", args.image_size, 16, MAX_IMAGE_SIZE)
