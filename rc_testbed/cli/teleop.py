"""`rc-testbed teleop`: drive a car yourself in a window and record it into a dataset."""

from __future__ import annotations

from rc_testbed.cli import validate


def register(subparsers) -> None:
    from rc_testbed.teleop.controls import RECORD_MODES, ControlConfig
    from rc_testbed.teleop.session import TeleopConfig
    from rc_testbed.teleop.window import GamepadMap
    from rc_testbed.world.interface import PROFILES

    t, c, g = TeleopConfig(), ControlConfig(), GamepadMap()
    p = subparsers.add_parser(
        "teleop",
        help="drive a car of a track task in a window (keyboard or gamepad), record button as in the paper",
        description="Arrows/WASD drive; R is the record button; Backspace erases the latest seconds; Space is the "
        "emergency stop; P pauses; Enter resets; Esc quits and saves. A gamepad: left stick steers (x) and "
        "drives (y), buttons A record, B erase, X e-stop, Back reset, Start pause. Needs a display "
        "(or xvfb-run) and pygame (pip install -e '.[teleop]').",
    )
    p.add_argument("--out", required=True, help="dataset folder: new, or one made by collect or teleop (grows)")
    p.add_argument("--task", default=t.task, help="track task to drive (rc-testbed tasks); default %(default)s")
    p.add_argument("--car", type=int, default=t.car, choices=[0, 1], help="1: drive the other car, car 0 is the expert")
    p.add_argument("--seconds", type=float, default=t.seconds, help="simulated seconds of the session (one episode)")
    p.add_argument(
        "--record-mode",
        default=c.record_mode,
        choices=RECORD_MODES,
        help="hold: records while the button is held (the paper's); toggle: press to start, press to stop",
    )
    p.add_argument("--erase-seconds", type=float, default=c.erase_seconds, help="what the erase button un-records")
    p.add_argument("--max-throttle", type=float, default=c.max_throttle, help="throttle of full up (0-1]")
    p.add_argument("--steer-axis", type=int, default=g.steer_axis, help="gamepad axis that steers")
    p.add_argument("--throttle-axis", type=int, default=g.throttle_axis, help="gamepad axis for throttle")
    p.add_argument("--no-realtime", action="store_true", help="step as fast as the machine goes (not 25 Hz)")
    p.add_argument("--screenshot", default=None, metavar="PNG", help="save the window's last frame")
    # Settings of a new dataset; an existing one keeps its own (asking for others is refused).
    p.add_argument("--image-size", type=int, default=None, help="fisheye side (px) of a new dataset (160)")
    p.add_argument("--profile", default=None, choices=sorted(PROFILES), help="vehicle interface of a new dataset")
    p.add_argument("--latency-ms", type=float, default=None, help="camera-to-wheel delay (ms) of a new dataset")
    p.add_argument("--no-randomize", action="store_true", help="a new dataset without domain randomisation")
    p.add_argument("--task-kwargs", default=None, metavar="JSON", help="suite task keywords as a JSON object")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from pathlib import Path

    from rc_testbed import suite
    from rc_testbed.cli.options import latency_s, parse_task_kwargs
    from rc_testbed.errors import ArgumentError
    from rc_testbed.teleop.controls import ControlConfig
    from rc_testbed.teleop.run import teleop
    from rc_testbed.teleop.session import TeleopConfig
    from rc_testbed.teleop.window import GamepadMap

    track_tasks = [task for domain, task in suite.ALL_TASKS if domain == "track"]
    if args.task not in track_tasks:
        raise ArgumentError(f"--task {args.task!r} is not a track task; choose one of {track_tasks}")
    validate.positive("--seconds", args.seconds, 3600, unit=" (sim seconds)")
    validate.positive("--erase-seconds", args.erase_seconds, 60, unit=" s")
    validate.positive("--max-throttle", args.max_throttle, 1.0)
    validate.int_range("--steer-axis", args.steer_axis, 0, 31)
    validate.int_range("--throttle-axis", args.throttle_axis, 0, 31)
    latency_s(args.latency_ms)
    asked: dict = {}
    if args.image_size is not None:
        asked["image_size"] = validate.int_range("--image-size", args.image_size, 16, 1024)
    if args.profile is not None:
        asked["interface"] = args.profile
    if args.latency_ms is not None:
        asked["latency_ms"] = args.latency_ms
    if args.no_randomize:
        asked["randomization"] = False
    controls = validate.build(
        ControlConfig, record_mode=args.record_mode, erase_seconds=args.erase_seconds, max_throttle=args.max_throttle
    )
    config = validate.build(
        TeleopConfig,
        task=args.task,
        car=args.car,
        seconds=args.seconds,
        controls=controls,
        task_kwargs=parse_task_kwargs(args.task_kwargs),
    )
    validate.output_dir("--out", args.out)
    screenshot = validate.output_file("--screenshot", args.screenshot) if args.screenshot else None
    result = teleop(
        Path(args.out),
        config,
        asked,
        gamepad=GamepadMap(steer_axis=args.steer_axis, throttle_axis=args.throttle_axis),
        pace=not args.no_realtime,
        screenshot=screenshot,
    )
    if result.path is None:
        print("nothing was driven: no episode written")
        return 0
    times = result.times
    print(
        f"wrote episode {result.index} ({result.path}): {result.frames} frames, {result.recorded_s:.1f} s recorded"
        + (
            f"; per tick {times['simulation_ms_per_tick']:.1f} ms simulation, {times['render_ms_per_tick']:.1f} ms "
            f"chase view, {times['other_ms_per_tick']:.1f} ms the rest, {times['late_ticks']} late ticks"
            if times
            else ""
        )
    )
    return 0
