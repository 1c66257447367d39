"""`rc-testbed evaluate`: closed-loop trials of a policy, scored like the paper's Table II."""

from __future__ import annotations

from rc_testbed.cli import validate
from rc_testbed.cli.options import (
    add_backend_options,
    add_interface_options,
    backend_from_args,
    latency_s,
    parse_task_kwargs,
)
from rc_testbed.errors import RCTestbedError


def register(subparsers) -> None:
    p = subparsers.add_parser("evaluate", help="run a policy closed loop at 25 Hz on held-out seeds; Table II scores")
    p.add_argument("--policy", required=True, help="'expert' or a checkpoint (or a run folder) from rc-testbed train")
    p.add_argument(
        "--protocol",
        default="single",
        choices=["single", "robustness"],
        help="single: one task under one condition; robustness: the standard matrix (the paper's two "
        "cases and a lap, ideal and paper interface, delays 0-100 ms, each randomisation group, "
        "a moving car), the expert beside the policy in every cell",
    )
    p.add_argument("--quick", action="store_true", help="robustness protocol: the short matrix (19 cells)")
    p.add_argument("--no-expert", action="store_true", help="robustness protocol: do not score the expert")
    p.add_argument("--task", default="overtake_straight", help="a track task (see rc-testbed tasks)")
    p.add_argument("--trials", type=int, default=None, help="trials per task (default 20; robustness --quick: 10)")
    p.add_argument("--out", required=True, help="folder for results.json, table.md, trajectories.png, video")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed set (trial seeds 1e6 + 1000 seed + k)")
    add_interface_options(p)
    p.add_argument(
        "--compute-ms",
        default=None,
        metavar="MS|measured",
        help="the policy's compute time in the vehicle interface (default: the profile's 12 ms, a Jetson "
        "TX2 assumption); 'measured': the median act() time of this policy on this machine",
    )
    p.add_argument("--trial-seconds", type=float, default=12.0)
    p.add_argument("--realtime", action="store_true", help="pace the loop to the wall clock, as on the car")
    p.add_argument("--no-video", action="store_true")
    p.add_argument(
        "--workers", type=int, default=1, help="processes running trials at once (one per core), or Ray tasks"
    )
    add_backend_options(p)
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda", "auto"])
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the results already in --out (the robustness protocol resumes instead)",
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_main)


# What one (single-protocol) evaluation leaves in --out.
RESULT_FILES = ("results.json", "table.md", "trajectories.png", "trial_*.mp4")


def _main(args) -> int:
    from rc_testbed import suite

    valid = [t for d, t in suite.ALL_TASKS if d == "track"]
    if args.task not in valid:
        raise RCTestbedError(f"unknown task {args.task!r}; track tasks are {valid}")
    if args.trials is not None and not 1 <= args.trials <= 1000:
        raise RCTestbedError(f"--trials must be in [1, 1000], got {args.trials}")
    if args.workers < 1:
        raise RCTestbedError(f"--workers must be >= 1, got {args.workers}")
    if not 0 <= args.seed < 1000:
        raise RCTestbedError(f"--seed must be in [0, 1000) (trial seeds 1e6 + 1000 seed + k), got {args.seed}")
    if not args.trial_seconds > 0:
        raise RCTestbedError(f"--trial-seconds must be > 0, got {args.trial_seconds}")
    backend = backend_from_args(args)
    device = args.device
    if device == "auto":
        import torch

        device = "cuda" if torch.cuda.is_available() else "cpu"
    out = validate.output_dir("--out", args.out)
    if args.protocol == "robustness":
        return _robustness(args, device, backend)
    replaced = validate.refuse_finished_output("--out", out, RESULT_FILES, "an evaluation", args.overwrite)
    from rc_testbed.deploy.evaluate import EvalConfig, evaluate, markdown_table
    from rc_testbed.deploy.evaluate import task_kwargs as trial_task_kwargs

    task_kwargs = parse_task_kwargs(args.task_kwargs)
    latency_s(args.latency_ms)
    if args.latency_ms is not None and args.compute_ms is not None:
        raise RCTestbedError(
            "--latency-ms rescales every delay part, the compute time too: give --compute-ms or --latency-ms, not both"
        )
    config = EvalConfig(
        compute_ms=_compute_ms(args, device),
        task=args.task,
        trials=args.trials or 20,
        seed=args.seed,
        trial_seconds=args.trial_seconds,
        interface=args.profile,
        latency_ms=args.latency_ms,
        task_kwargs=task_kwargs,
        realtime=args.realtime,
        video_trial=None if args.no_video else 0,
        device=device,
        workers=args.workers,
    )
    # The very keywords the trials will run with, checked before any trial starts.
    suite.make_config("track", args.task, trial_task_kwargs(config, needs_pixels=False))
    for path in replaced:  # the settings are good: the old results may go
        path.unlink(missing_ok=True)
    results = evaluate(args.policy, config, args.out, progress=not args.no_progress, backend=backend)
    print(markdown_table([results]))
    timing = results["timing"]
    print(
        f"control rate {timing['control_rate_sim_hz']:.1f} Hz sim, {timing['control_rate_wall_hz']:.1f} Hz wall "
        f"(real-time factor {timing['real_time_factor']:.2f}); policy latency p50 "
        f"{timing['policy_latency_ms']['p50']:.1f} ms, p99 {timing['policy_latency_ms']['p99']:.1f} ms"
    )
    print(f"wrote {args.out}/results.json, table.md, trajectories.png")
    return 0


def _robustness(args, device: str, backend) -> int:
    from rc_testbed.deploy.robustness import RobustnessConfig, run_robustness

    if args.task_kwargs or args.latency_ms is not None or args.compute_ms is not None or args.profile != "paper":
        raise RCTestbedError(
            "--task-kwargs, --latency-ms, --compute-ms and --profile set one condition; the "
            "robustness protocol runs its own matrix (drop them, or use --protocol single)"
        )
    config = RobustnessConfig(
        trials=args.trials or (10 if args.quick else 20),
        seed=args.seed,
        quick=args.quick,
        workers=args.workers,
        device=device,
        include_expert=not args.no_expert,
        trial_seconds=args.trial_seconds,
    )
    try:
        report = run_robustness(args.policy, config, args.out, progress=not args.no_progress, backend=backend)
    except ValueError as err:  # a folder made with other settings: the message names the keys
        raise RCTestbedError(str(err)) from None
    print(f"{len(report['rows'])} cells; wrote {args.out}/robustness.md, robustness.json, robustness.png")
    return 0


def _compute_ms(args, device: str) -> float | None:
    if args.compute_ms is None:
        return None
    if args.compute_ms == "measured":
        from rc_testbed.deploy.evaluate import measured_compute_ms
        from rc_testbed.deploy.policies import load_policy

        policy = load_policy(args.policy, device=device)
        if not policy.needs_pixels:
            return None  # the expert reads the simulator: nothing to measure
        value = measured_compute_ms(policy)
        print(f"measured policy compute time: {value:.2f} ms per frame on {device}")
        return value
    try:
        value = float(args.compute_ms)
    except ValueError:
        raise RCTestbedError(f"--compute-ms must be milliseconds or 'measured', got {args.compute_ms!r}") from None
    if not 0 <= value < 1000:
        raise RCTestbedError(f"--compute-ms must be in [0, 1000) ms, got {value}")
    return value
