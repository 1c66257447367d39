"""The real window and the person's hands: pygame (SDL 2) display, keyboard and gamepad.

`open_window()` needs a display (a desktop, Xvfb, or SDL's dummy driver that tests
use); without one it raises `NoDisplay`, a one-line error. `PygameInputs.poll()` turns
the SDL events of one tick into `controls.Inputs`. Held keys are tracked from the
key-down and key-up events themselves (not from SDL's keyboard state), so events a
test posts into the queue drive exactly as a keyboard would.

Keyboard                          Gamepad (SDL joystick numbering, see --steer-axis)
  arrows / WASD  steer, throttle    left stick x: steering, left stick y: throttle
  R              record button      button 0 (A)
  Backspace      erase latest       button 1 (B)
  Space          emergency stop     button 2 (X)
  P              pause              button 7 (Start)
  Enter          reset (new start)  button 6 (Back)
  Esc / close    quit (saves)
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import numpy as np

from rc_testbed.errors import RCTestbedError
from rc_testbed.teleop.controls import Inputs
from rc_testbed.teleop.session import View

FISHEYE_PX = 320  # the 160 px camera frame at twice its size
CHASE_SIZE = (320, 427)  # height, width: a 4:3 view from behind
OVERLAY_PX = 96  # text strip under the two views
BACKGROUND = (24, 24, 28)
RECORD_RED = (220, 40, 40)
WINDOW_CLASS = "rc-testbed"


class NoDisplay(RCTestbedError):
    """No screen to open a window on."""


class TeleopUnavailable(RCTestbedError):
    """pygame is not installed."""


def import_pygame():
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    # SDL would draw the window through an OpenGL (GLX) renderer on X11, on the thread that holds
    # MuJoCo's EGL context: Mesa refuses one of the two (BadAccess / EGL_BAD_ACCESS). The window
    # needs no GPU (two images and text per tick), so SDL blits in software instead.
    os.environ.setdefault("SDL_FRAMEBUFFER_ACCELERATION", "0")
    os.environ.setdefault("SDL_VIDEO_X11_WMCLASS", WINDOW_CLASS)  # what window managers (and xdotool) find it by
    try:
        import pygame  # noqa: PLC0415 - optional dependency (extra "teleop"), only for a window
    except ImportError:
        raise TeleopUnavailable(
            'rc-testbed teleop needs pygame: pip install -e ".[teleop]" (or pip install pygame)'
        ) from None
    return pygame


def has_display() -> bool:
    """True when SDL can open a window here: a display server, or a driver chosen explicitly (dummy, kmsdrm)."""
    if os.environ.get("SDL_VIDEODRIVER"):
        return True
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


NO_DISPLAY = (
    "no display to open the teleop window on (DISPLAY and WAYLAND_DISPLAY are unset): run it on a desktop, "
    "over `ssh -X`, or on a virtual screen: xvfb-run -s '-screen 0 1024x768x24' rc-testbed teleop ..."
)


@dataclass(frozen=True)
class GamepadMap:
    """Which stick axes and buttons do what (SDL joystick numbering; pads differ, so each is a flag)."""

    steer_axis: int = 0
    throttle_axis: int = 1
    invert_throttle: bool = True  # SDL reads a stick pushed forward as negative
    record: int = 0
    erase: int = 1
    estop: int = 2
    reset: int = 6
    pause: int = 7


class PygameInputs:
    """SDL events -> `Inputs`, one tick at a time."""

    def __init__(self, pygame, gamepad: GamepadMap = GamepadMap()):
        self.pg = pygame
        self.gamepad = gamepad
        k = pygame
        self._keys = {
            k.K_LEFT: "left",
            k.K_a: "left",
            k.K_RIGHT: "right",
            k.K_d: "right",
            k.K_UP: "up",
            k.K_w: "up",
            k.K_DOWN: "down",
            k.K_s: "down",
        }
        self._buttons = {
            k.K_BACKSPACE: "erase",
            k.K_SPACE: "estop",
            k.K_p: "pause",
            k.K_RETURN: "reset",
            k.K_ESCAPE: "quit",
        }
        g = gamepad
        self._pad_buttons = {g.erase: "erase", g.estop: "estop", g.pause: "pause", g.reset: "reset"}
        self._held: set[str] = set()
        self._record_key = False
        self._record_pad = False
        self._axes: dict[int, float] = {}
        self._joysticks: dict = {}
        pygame.joystick.init()
        for i in range(pygame.joystick.get_count()):
            self._open_joystick(i)

    def _open_joystick(self, device_index: int) -> None:
        stick = self.pg.joystick.Joystick(device_index)
        self._joysticks[stick.get_instance_id()] = stick

    @property
    def gamepads(self) -> list[str]:
        return [j.get_name() for j in self._joysticks.values()]

    def poll(self) -> Inputs:
        pg, pressed = self.pg, set()
        for event in pg.event.get():
            if event.type == pg.QUIT:
                pressed.add("quit")
            elif event.type in (pg.KEYDOWN, pg.KEYUP):
                down = event.type == pg.KEYDOWN
                if event.key in self._keys:
                    (self._held.add if down else self._held.discard)(self._keys[event.key])
                elif event.key == pg.K_r:
                    self._record_key = down
                    if down:
                        pressed.add("record")
                elif down and event.key in self._buttons:
                    pressed.add(self._buttons[event.key])
            elif event.type == pg.JOYAXISMOTION:
                self._axes[event.axis] = float(event.value)
            elif event.type in (pg.JOYBUTTONDOWN, pg.JOYBUTTONUP):
                down = event.type == pg.JOYBUTTONDOWN
                if event.button == self.gamepad.record:
                    self._record_pad = down
                    if down:
                        pressed.add("record")
                elif down and event.button in self._pad_buttons:
                    pressed.add(self._pad_buttons[event.button])
            elif event.type == pg.JOYDEVICEADDED:
                self._open_joystick(event.device_index)
            elif event.type == pg.JOYDEVICEREMOVED:
                self._joysticks.pop(event.instance_id, None)
                self._axes.clear()  # a pad pulled out mid-turn must not keep steering
        throttle = self._axes.get(self.gamepad.throttle_axis)
        if throttle is not None and self.gamepad.invert_throttle:
            throttle = -throttle
        return Inputs(
            held=frozenset(self._held),
            pressed=frozenset(pressed),
            record_held=self._record_key or self._record_pad,
            steer_axis=self._axes.get(self.gamepad.steer_axis),
            throttle_axis=throttle,
        )


class TeleopWindow:
    """Fisheye | chase view, with a text strip: speed, lane offset, recording, time, overtakes."""

    def __init__(self, pygame, caption: str = "rc_testbed teleop"):
        self.pg = pygame
        if not has_display():
            raise NoDisplay(NO_DISPLAY)
        try:
            pygame.display.init()
            pygame.font.init()
            self.size = (FISHEYE_PX + CHASE_SIZE[1], max(FISHEYE_PX, CHASE_SIZE[0]) + OVERLAY_PX)
            self.screen = pygame.display.set_mode(self.size)
        except pygame.error as err:
            raise NoDisplay(f"cannot open the teleop window ({err}); {NO_DISPLAY}") from None
        pygame.display.set_caption(caption)
        self.font = pygame.font.Font(None, 26)
        self.small = pygame.font.Font(None, 20)

    def draw(self, view: View, chase: np.ndarray, *, paused: bool, estopped: bool, help_text: str) -> None:
        pg, screen = self.pg, self.screen
        screen.fill(BACKGROUND)
        screen.blit(self._surface(view.fisheye, (FISHEYE_PX, FISHEYE_PX)), (0, 0))
        screen.blit(self._surface(chase, (CHASE_SIZE[1], CHASE_SIZE[0])), (FISHEYE_PX, 0))
        top = max(FISHEYE_PX, CHASE_SIZE[0])
        if view.recording:
            pg.draw.circle(screen, RECORD_RED, (18, 18), 10)
        state = "E-STOP" if estopped else "PAUSED" if paused else "REC" if view.recording else "not recording"
        line1 = (
            f"{view.speed_mps * 3.6:5.1f} km/h   lane offset {view.lateral_m:+.2f} m   {state}   "
            f"time {view.time_s:5.1f} s   recorded {view.recorded_s:5.1f} s   overtakes {view.overtakes}"
        )
        screen.blit(self.font.render(line1, True, (235, 235, 235)), (10, top + 10))
        screen.blit(self.small.render(view.message, True, (250, 200, 90)), (10, top + 40))
        screen.blit(self.small.render(help_text, True, (160, 160, 170)), (10, top + 66))
        pg.display.flip()

    def _surface(self, image: np.ndarray, size: tuple[int, int]):
        surface = self.pg.surfarray.make_surface(np.ascontiguousarray(np.swapaxes(image, 0, 1)))
        return self.pg.transform.smoothscale(surface, size)

    def pixels(self) -> np.ndarray:
        """The window's pixels as uint8 (height, width, 3), what was last drawn."""
        return np.swapaxes(self.pg.surfarray.array3d(self.screen), 0, 1).copy()

    def save(self, path) -> None:
        self.pg.image.save(self.screen, str(path))

    def close(self) -> None:
        self.pg.display.quit()


HELP_TEXT = {
    "hold": "arrows/WASD drive   hold R record   Backspace erase   Space e-stop   P pause   Enter reset   Esc quit",
    "toggle": "arrows/WASD drive   R record on/off   Backspace erase   Space e-stop   P pause   Enter reset   Esc quit",
}
