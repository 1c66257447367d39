"""`rc-testbed teleop` end to end: SDL events in, a dataset episode out (SDL's dummy video driver, EGL frames).

Events are posted into SDL's queue before each tick, as a keyboard or a gamepad would
put them there; the window code reads them like real ones. One test opens the real
window on Xvfb and reads the screen back.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pygame = pytest.importorskip("pygame", reason="teleop needs pygame: pip install -e '.[teleop]'")

from rc_testbed.data import open_dataset, read_episode, summarize  # noqa: E402
from rc_testbed.data.episodes import HUMAN_SOURCE, human_episode_index  # noqa: E402
from rc_testbed.teleop.controls import ControlConfig  # noqa: E402
from rc_testbed.teleop.session import TeleopConfig  # noqa: E402

pytestmark = pytest.mark.render

NO_RANDOMIZATION = {"randomization": False}


@pytest.fixture
def dummy_video(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")
    yield
    pygame.quit()


def script(events: dict[int, list[tuple[int, dict]]]):
    """before_tick hook posting SDL events at given ticks."""

    def post(tick: int) -> None:
        for kind, fields in events.get(tick, []):
            pygame.event.post(pygame.event.Event(kind, **fields))

    return post


def key(kind: int, k: int) -> tuple[int, dict]:
    return (kind, {"key": k, "mod": 0, "unicode": "", "scancode": 0})


def run_session(out, config, events, **kwargs):
    from rc_testbed.teleop.run import teleop

    return teleop(
        out, config, kwargs.pop("collect", NO_RANDOMIZATION), pace=False, before_tick=script(events), **kwargs
    )


def test_keyboard_drive_record_a_return_to_lane_erase_it_record_again(tmp_path, dummy_video):
    down, up = pygame.KEYDOWN, pygame.KEYUP
    events = {
        0: [key(down, pygame.K_UP)],  # throttle held all session
        20: [key(down, pygame.K_RIGHT)],  # drift out to the right ...
        30: [key(up, pygame.K_RIGHT)],
        35: [key(down, pygame.K_r), key(down, pygame.K_LEFT)],  # ... record the return to the lane
        50: [key(up, pygame.K_LEFT)],
        55: [key(up, pygame.K_r)],
        60: [key(down, pygame.K_BACKSPACE), key(up, pygame.K_BACKSPACE)],  # erase it (the last 3 s)
        70: [key(down, pygame.K_r)],  # a second recording, kept
        80: [key(up, pygame.K_r)],
    }
    result = run_session(tmp_path / "ds", TeleopConfig(task="lane_keep", seconds=4.0), events)
    assert result.index == human_episode_index(0) == HUMAN_SOURCE * 1_000_000
    episode = read_episode(result.path)
    car = episode["cars"][0]
    assert len(car["gate"]) == 100  # 4 s at 25 Hz
    assert np.flatnonzero(car["gate"]).tolist() == list(range(70, 80))
    assert result.recorded_s == pytest.approx(0.4)
    # Labels are what the person sent, tick by tick (keyboard ramps: 0.06 a tick of throttle up to
    # its 0.6 cap, 0.16 a tick of steering up to full lock, back to centre at 0.32 a tick).
    assert car["throttle"][:12] == pytest.approx([0.06 * (i + 1) for i in range(10)] + [0.6, 0.6])
    right = [-0.16, -0.32, -0.48, -0.64, -0.8, -0.96, -1.0, -1.0, -1.0, -1.0, -0.68, -0.36, -0.04, 0.0, 0.0]
    assert car["steering"][20:35] == pytest.approx(right)
    assert car["steering"][35:42] == pytest.approx([0.16, 0.32, 0.48, 0.64, 0.8, 0.96, 1.0])
    assert np.array_equal(car["steering"], car["executed_steering"])
    assert np.array_equal(car["throttle"], car["executed_throttle"])
    # Mode: a recorded correction on lane keeping is `recovery`; the erased one went back to `lap`.
    assert set(car["mode"][70:80].tolist()) == {1} and set(car["mode"][35:55].tolist()) == {0}
    assert episode["attrs"]["driver"] == "human" and episode["attrs"]["drivers"] == ["human"]
    assert episode["attrs"]["config"]["teleop"]["task"] == "lane_keep"
    assert json.loads((tmp_path / "ds" / "dataset.json").read_text())["teleop_sessions"][0]["frames"] == 100


def test_gamepad_sticks_are_proportional_and_toggle_mode_latches(tmp_path, dummy_video):
    axis, button_down = pygame.JOYAXISMOTION, pygame.JOYBUTTONDOWN
    events = {
        0: [
            (axis, {"joy": 0, "instance_id": 0, "axis": 0, "value": 0.54}),
            (axis, {"joy": 0, "instance_id": 0, "axis": 1, "value": -1.0}),
        ],
        5: [(button_down, {"joy": 0, "instance_id": 0, "button": 0})],
        10: [(button_down, {"joy": 0, "instance_id": 0, "button": 0})],
        15: [(axis, {"joy": 0, "instance_id": 0, "axis": 0, "value": 0.02})],  # inside the dead zone: centred
    }
    config = TeleopConfig(task="lane_keep", seconds=1.0, controls=ControlConfig(record_mode="toggle"))
    result = run_session(tmp_path / "ds", config, events)
    car = read_episode(result.path)["cars"][0]
    assert np.flatnonzero(car["gate"]).tolist() == list(range(5, 10))
    assert car["steering"][:15] == pytest.approx([-0.5] * 15)  # stick right: (0.54 - 0.08) / 0.92, steering right
    assert car["steering"][15] == pytest.approx(-0.5 + 8.0 * 0.04)  # released: the ramp back to centre
    assert car["throttle"][:15] == pytest.approx([0.6] * 15)  # stick fully forward: the throttle cap


def test_human_episodes_join_a_collected_dataset_and_the_expert_drives_the_other_car(tmp_path, dummy_video):
    from rc_testbed.collect.episode import CollectConfig
    from rc_testbed.collect.runner import collect
    from rc_testbed.policy.train import split_episodes

    ds = tmp_path / "ds"
    collect(ds, CollectConfig(plan="laps", episodes=2, episode_seconds=1.0, randomization=False), progress=False)
    events = {0: [key(pygame.KEYDOWN, pygame.K_r)], 10: [key(pygame.KEYUP, pygame.K_r)]}
    config = TeleopConfig(task="overtake_straight", car=1, seconds=1.0)
    first = run_session(ds, config, events, collect=None)
    second = run_session(ds, config, {}, collect=None)
    assert (first.index, second.index) == (human_episode_index(0), human_episode_index(1))
    episode = read_episode(first.path)
    assert episode["attrs"]["drivers"] == ["OvertakeDriver", "human"]  # car 0: the expert overtaking the person
    assert episode["cars"][1]["gate"][:10].all() and not episode["cars"][1]["gate"][10:].any()
    assert episode["cars"][0]["gate"].any()  # the expert records its own driving, as in collect
    assert episode["cars"][0]["images"].shape == (25, 160, 160, 3)  # the dataset's camera
    drivers = summarize(ds)["drivers"]
    assert drivers["human"]["episodes"] == 2 and drivers["human"]["gated_frames"] == 10
    assert drivers["LaneKeeper"]["episodes"] == 2
    dataset = open_dataset(ds, load_images=False)
    train, val = split_episodes(dataset.episodes, 0.5, 0, dataset.episode_attrs)
    assert len([e for e in val if e >= human_episode_index(0)]) == 1  # human episodes are split on their own


def test_an_existing_dataset_keeps_its_settings(tmp_path, dummy_video):
    from rc_testbed.data.schema import DatasetError

    ds = tmp_path / "ds"
    run_session(ds, TeleopConfig(task="lane_keep", seconds=0.2), {}, collect={"image_size": 64, "randomization": False})
    with pytest.raises(DatasetError, match="image_size: 64 here, 96 asked"):
        run_session(ds, TeleopConfig(task="lane_keep", seconds=0.2), {}, collect={"image_size": 96})
    again = run_session(ds, TeleopConfig(task="lane_keep", seconds=0.2), {}, collect=None)
    assert read_episode(again.path)["cars"][0]["images"].shape[1:3] == (64, 64)


def test_ctrl_c_saves_the_session_driven_so_far(tmp_path, dummy_video):
    def interrupt(tick):
        if tick == 12:
            raise KeyboardInterrupt

    from rc_testbed.teleop.run import teleop

    with pytest.raises(KeyboardInterrupt):
        teleop(tmp_path / "ds", TeleopConfig(seconds=5.0), NO_RANDOMIZATION, pace=False, before_tick=interrupt)
    episode = read_episode(tmp_path / "ds" / "episodes" / f"episode_{human_episode_index(0)}.h5")
    assert len(episode["cars"][0]["gate"]) == 12
    assert episode["attrs"]["end_status"] == "quit"


def _cli(*args, env=None, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "rc_testbed", "teleop", *args], capture_output=True, text=True, env=env, timeout=timeout
    )


def test_without_a_display_the_command_says_so_in_one_line_and_writes_nothing(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}
    out = _cli("--out", str(tmp_path / "ds"), env=env)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0] and "xvfb-run" in lines[0]
    assert not (tmp_path / "ds").exists()


def test_bad_options_get_one_line(tmp_path):
    out = _cli("--out", str(tmp_path / "ds"), "--task", "no_such_task")
    assert out.returncode == 2 and "is not a track task" in out.stderr
    out = _cli(
        "--out",
        str(tmp_path / "ds"),
        "--task",
        "lane_keep",
        "--car",
        "1",
        env={**os.environ, "SDL_VIDEODRIVER": "dummy"},
    )
    assert out.returncode == 2 and "has one car" in out.stderr.strip().splitlines()[-1]


def read_xwd(path: Path) -> np.ndarray:
    """An X window dump (what Xvfb -fbdir keeps of its screen) as uint8 (H, W, 3) RGB; 24/32-bit TrueColor only."""
    raw = path.read_bytes()
    header = struct.unpack(">25I", raw[:100])
    header_size, width, height = header[0], header[4], header[5]
    byte_order, bits_per_pixel, bytes_per_line, ncolors = header[7], header[11], header[12], header[19]
    assert bits_per_pixel == 32, f"expected a 32-bit screen, got {bits_per_pixel}"
    start = header_size + 12 * ncolors
    pixels = np.frombuffer(raw, np.uint8, count=bytes_per_line * height, offset=start).reshape(height, bytes_per_line)
    pixels = pixels[:, : width * 4].reshape(height, width, 4)
    # LSBFirst (0): each pixel is B, G, R, pad in memory.
    return pixels[..., [2, 1, 0]] if byte_order == 0 else pixels[..., [1, 2, 3]]


def _window_position(window: str, env: dict) -> tuple[int, int]:
    geometry = subprocess.run(
        ["xdotool", "getwindowgeometry", "--shell", window], env=env, capture_output=True, text=True, timeout=10
    ).stdout
    where = dict(line.split("=") for line in geometry.split())
    return int(where["X"]), int(where["Y"])


@pytest.mark.slow
def test_the_real_window_on_xvfb_shows_the_fisheye_and_takes_real_key_presses(tmp_path):
    if shutil.which("Xvfb") is None or shutil.which("xdotool") is None:
        pytest.skip("needs Debian's xvfb and xdotool (.ci/run installs them)")
    display = f":{90 + os.getpid() % 9}"
    fbdir = tmp_path / "fb"
    fbdir.mkdir()
    xvfb = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", "1024x768x24", "-fbdir", str(fbdir), "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    env = {**os.environ, "DISPLAY": display}
    env.pop("SDL_VIDEODRIVER", None)
    try:
        time.sleep(1.0)
        out = tmp_path / "ds"
        cmd = [sys.executable, "-m", "rc_testbed", "teleop", "--out", str(out), "--seconds", "8", "--no-randomize"]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        window = ""
        for _ in range(120):  # the window appears once the scene is built
            found = subprocess.run(
                ["xdotool", "search", "--classname", "^rc-testbed$"], env=env, capture_output=True, text=True
            )
            window = found.stdout.split()[0] if found.stdout.split() else ""
            if window:
                break
            time.sleep(0.5)
        assert window, f"no teleop window appeared: {proc.stderr.read() if proc.poll() is not None else ''}"
        time.sleep(1.0)  # SDL centres the window once it is mapped
        x, y = _window_position(window, env)
        # No window manager on Xvfb: keys go to the window under the pointer.
        subprocess.run(["xdotool", "mousemove", str(x + 200), str(y + 200)], env=env, timeout=10)
        subprocess.run(["xdotool", "keydown", "Up", "keydown", "r"], env=env, timeout=10)
        time.sleep(2.0)
        screen = read_xwd(fbdir / "Xvfb_screen0")
        assert _window_position(window, env) == (x, y)
        subprocess.run(["xdotool", "keyup", "r", "keyup", "Up", "key", "Escape"], env=env, timeout=10)
        stdout, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 0, stderr
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)
    fisheye = screen[y : y + 320, x : x + 320].astype(int)
    # The 185-degree image circle: black outside it (the corners), the scene inside (the top-left
    # corner is left out: it carries the red recording dot while R is held).
    for corner in (fisheye[:24, -24:], fisheye[-24:, :24], fisheye[-24:, -24:]):
        assert corner.max() < 12
    centre = fisheye[100:220, 100:220]
    assert centre.mean() > 40 and centre.std() > 5  # sky, track and floor, not a flat fill
    chase = screen[y : y + 320, x + 320 : x + 747].astype(int)
    assert chase[:24, :24].mean() > 40  # the chase view fills its rectangle (a pinhole camera)
    # The key presses reached the car through the real window: it drove and recorded.
    episode = read_episode(next((out / "episodes").glob("episode_*.h5")))
    assert episode["cars"][0]["throttle"].max() > 0.3
    assert episode["cars"][0]["gate"].any()
    assert "wrote episode" in stdout
