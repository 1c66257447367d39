"""`rc-testbed demo`: collect, train the 3D-CNN, evaluate it closed loop, write a report."""

from __future__ import annotations


def register(subparsers) -> None:
    from rc_testbed.cli.options import add_backend_options
    from rc_testbed.pipeline.demo import DemoConfig

    d = DemoConfig()
    p = subparsers.add_parser("demo", help="end-to-end OP-CAS pipeline on built-in defaults (~15 min on 2 cores)")
    p.add_argument("--out", default="runs/demo", help="output folder (an interrupted demo resumes)")
    p.add_argument("--episodes", type=int, default=d.episodes)
    p.add_argument("--episode-seconds", type=float, default=d.episode_seconds)
    p.add_argument("--workers", type=int, default=d.workers)
    p.add_argument("--epochs", type=int, default=d.epochs, help="behavioural-cloning epochs")
    p.add_argument("--dagger-rounds", type=int, default=d.dagger.rounds, help="0: behavioural cloning only")
    p.add_argument("--dagger-episodes", type=int, default=d.dagger.episodes, help="episodes per DAgger round")
    p.add_argument("--dagger-epochs", type=int, default=d.dagger.epochs, help="fine-tuning epochs per round")
    p.add_argument("--trials", type=int, default=d.evaluation.trials, help="closed-loop trials per task and policy")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--device", default=d.device, choices=["auto", "cpu", "cuda"])
    add_backend_options(p)
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed.cli import validate
    from rc_testbed.cli.options import backend_from_args
    from rc_testbed.data.episodes import EPISODES_PER_SOURCE, MAX_ROUNDS

    # The demo collects, trains, runs DAgger and evaluates with these: the same bounds as those commands.
    validate.int_range("--episodes", args.episodes, 2, EPISODES_PER_SOURCE)  # one episode is held out
    validate.positive("--episode-seconds", args.episode_seconds, unit=" (sim seconds)")
    validate.int_range("--workers", args.workers, 1, 256)
    backend = backend_from_args(args)
    validate.int_range("--epochs", args.epochs, 1, 100_000)
    validate.int_range("--dagger-rounds", args.dagger_rounds, 0, MAX_ROUNDS)
    validate.int_range("--dagger-episodes", args.dagger_episodes, 1, EPISODES_PER_SOURCE)
    validate.int_range("--dagger-epochs", args.dagger_epochs, 1, 100_000)
    validate.int_range("--trials", args.trials, 1, 1000)
    validate.seed("--seed", args.seed, 99, " (it is the collection's base seed too)")
    validate.device("--device", args.device)
    validate.output_dir("--out", args.out)
    import dataclasses

    from rc_testbed.pipeline.demo import DemoConfig, DemoDagger, DemoEvaluation, run_demo

    config = DemoConfig(
        episodes=args.episodes,
        episode_seconds=args.episode_seconds,
        workers=args.workers,
        epochs=args.epochs,
        dagger=dataclasses.replace(
            DemoDagger(), rounds=args.dagger_rounds, episodes=args.dagger_episodes, epochs=args.dagger_epochs
        ),
        evaluation=dataclasses.replace(DemoEvaluation(), trials=args.trials),
        seed=args.seed,
        device=args.device,
    )
    report = run_demo(args.out, config, backend=backend)
    print(report.read_text())
    print(f"report: {report}")
    return 0
