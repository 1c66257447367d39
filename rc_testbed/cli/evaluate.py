"""`rc-testbed evaluate`: closed-loop trials of a policy, scored like the paper's Table II."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser("evaluate", help="run a policy closed loop at 25 Hz on held-out seeds; Table II scores")
    p.add_argument("--policy", required=True, help="'expert' or a checkpoint (or a run folder) from rc-testbed train")
    p.add_argument("--task", default="overtake_straight", help="a track task (see rc-testbed tasks)")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--out", required=True, help="folder for results.json, table.md, trajectories.png, video")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed set (trial seeds 1e6 + 1000 seed + k)")
    p.add_argument("--latency-ms", type=float, default=0.0, help="modelled actuation latency")
    p.add_argument("--trial-seconds", type=float, default=12.0)
    p.add_argument("--realtime", action="store_true", help="pace the loop to the wall clock, as on the car")
    p.add_argument("--no-video", action="store_true")
    p.add_argument("--workers", type=int, default=1, help="processes running trials at once (one per core)")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda", "auto"])
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed import suite
    from rc_testbed.deploy.evaluate import EvalConfig, evaluate, markdown_table

    valid = [t for d, t in suite.ALL_TASKS if d == "track"]
    if args.task not in valid:
        raise SystemExit(f"rc-testbed evaluate: unknown task {args.task!r}; track tasks are {valid}")
    device = args.device
    if device == "auto":
        import torch

        device = "cuda" if torch.cuda.is_available() else "cpu"
    config = EvalConfig(
        task=args.task,
        trials=args.trials,
        seed=args.seed,
        trial_seconds=args.trial_seconds,
        actuation_latency_s=args.latency_ms / 1000.0,
        realtime=args.realtime,
        video_trial=None if args.no_video else 0,
        device=device,
        workers=args.workers,
    )
    results = evaluate(args.policy, config, args.out, progress=not args.no_progress)
    print(markdown_table([results]))
    timing = results["timing"]
    print(f"control rate {timing['control_rate_sim_hz']:.1f} Hz sim, {timing['control_rate_wall_hz']:.1f} Hz wall "
          f"(real-time factor {timing['real_time_factor']:.2f}); policy latency p50 "
          f"{timing['policy_latency_ms']['p50']:.1f} ms, p99 {timing['policy_latency_ms']['p99']:.1f} ms")
    print(f"wrote {args.out}/results.json, table.md, trajectories.png")
    return 0
