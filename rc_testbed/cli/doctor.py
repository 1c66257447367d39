"""`rc-testbed doctor`: can this machine render, on what, and how fast?"""

from __future__ import annotations

import sys


def register(subparsers) -> None:
    p = subparsers.add_parser("doctor", help="check the OpenGL back end and measure fisheye rendering speed")
    p.add_argument("--seconds", type=float, default=1.0, help="measuring time per figure (s)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed import gl
    from rc_testbed.cli import validate

    validate.positive("--seconds", args.seconds, high=600.0, unit=" (seconds)")

    try:
        info = gl.backend_info()
    except gl.GLUnavailableError as err:
        print(err, file=sys.stderr)
        return 1
    print(f"MUJOCO_GL back end : {info.backend}")
    print(f"GL renderer        : {info.renderer} ({info.vendor}, OpenGL {info.version})")
    print(f"hardware           : {'software (CPU rasteriser: slow)' if info.software else 'GPU'}")
    print(f"mujoco version     : {info.mujoco_version}")
    if info.software:
        print(f"LP_NUM_THREADS     : {gl.describe_llvmpipe_threads(info.llvmpipe_threads)}")

    from rc_testbed.bench import fisheye as fb

    try:
        model, data, label = fb.bench_scene()
        fish = fb.fisheye_fps(model, data, fb.MOUNTS[:1], fb.BENCH_LENS, "fast", args.seconds)
        pin = fb.pinhole_fps(model, data, fb.MOUNTS[0], 160, "fast", args.seconds)
    except Exception as err:  # report any rendering failure as a failed check
        print(f"rendering failed: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    print(f"fisheye 185 deg    : {fish:.0f} frames/s (160x160, {label}, quality=fast)")
    print(f"pinhole            : {pin:.0f} frames/s (mujoco.Renderer 160x160)")
    if info.software:
        print("note: software rendering; set MUJOCO_GL=egl on a machine with a GPU driver for ~10-100x speed")
    return 0
