"""Options several commands share: the vehicle interface, `--task-kwargs`, and where jobs run."""

from __future__ import annotations

import json

from rc_testbed.errors import RCTestbedError


def add_interface_options(p, latency_help: str = "mean camera-to-wheel delay (ms) of the vehicle interface") -> None:
    from rc_testbed.world.interface import DEFAULT_PROFILE, PROFILES

    p.add_argument(
        "--profile",
        default=DEFAULT_PROFILE,
        choices=sorted(PROFILES),
        help="vehicle interface of every car: the paper's car (delays, servo slew, hobby ESC) or "
        "'ideal' (none of them)",
    )
    p.add_argument("--latency-ms", type=float, default=None, help=f"{latency_help}; default: the profile's own")
    p.add_argument(
        "--task-kwargs",
        default=None,
        metavar="JSON",
        help='suite task keywords as a JSON object, e.g. \'{"randomization": "appearance", "speed_ratio": 0.6}\'',
    )


def parse_task_kwargs(text: str | None) -> dict:
    """The `--task-kwargs` JSON object (empty without the flag); one-line errors."""
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise RCTestbedError(
            f"--task-kwargs is not valid JSON ({err.msg} at column {err.colno}): "
            f"give an object such as '{{\"randomization\": true}}'"
        ) from None
    if not isinstance(value, dict):
        raise RCTestbedError(f"--task-kwargs must be a JSON object of task keywords, got {text!r}")
    if "random" in value:
        raise RCTestbedError("--task-kwargs may not set 'random': episode seeds come from --seed")
    return value


def latency_s(latency_ms: float | None) -> float | None:
    if latency_ms is None:
        return None
    if not (latency_ms == latency_ms and 0 <= latency_ms < 10_000):  # NaN fails the first test
        raise RCTestbedError(f"--latency-ms must be a number of milliseconds in [0, 10000), got {latency_ms}")
    return latency_ms / 1000.0


def check_task_kwargs(domain: str, tasks, kwargs: dict) -> None:
    """Build each task's config once so a bad keyword fails before any work starts."""
    from rc_testbed import suite

    for task in tasks:
        suite.make_config(domain, task, kwargs)


def add_backend_options(p) -> None:
    """--backend, --ray-address, --gpus-per-task (the command has its own --workers)."""
    p.add_argument(
        "--backend",
        default="local",
        choices=["local", "ray"],
        help="where episodes or trials run: local processes, or Ray tasks (pip install -e '.[ray]'); "
        "with ray, --workers is how many run at once",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="HOST:PORT",
        help="join the Ray cluster there (default: $RAY_ADDRESS, else a local Ray instance on 127.0.0.1)",
    )
    p.add_argument(
        "--gpus-per-task",
        type=float,
        default=0.0,
        help="ray: GPUs each task asks for (rendering uses the GPU Ray assigns); default 0",
    )


def backend_from_args(args):
    """The `rc_testbed.backends.Backend` the flags ask for; one-line errors, Ray checked up front."""
    from rc_testbed.backends import Backend, import_ray

    # Backend checks the combination itself (a ConfigError: one line); only the flag's range is the CLI's.
    if not 0 <= args.gpus_per_task <= 64:  # NaN fails too
        raise RCTestbedError(f"--gpus-per-task must be in [0, 64], got {args.gpus_per_task}")
    if args.backend == "ray":
        import_ray()  # not installed: says how, before any work starts
    return Backend(
        kind=args.backend, workers=args.workers, ray_address=args.ray_address, gpus_per_task=args.gpus_per_task
    )
