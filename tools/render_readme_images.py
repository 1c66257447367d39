"""Render the README's pictures: the circuit from above, a chase view, and the fisheye.

.venv/bin/python tools/render_readme_images.py [--out docs/images]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import mujoco
import numpy as np

import rc_testbed  # noqa: F401  (EGL before mujoco's renderer loads)
from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer
from rc_testbed.world.scene import SceneConfig, build_model, pose_on_track, set_car_pose
from rc_testbed.world.track import LANE_OUTER, lane_center_offset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="docs/images")
    out = Path(parser.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    config = SceneConfig(n_cars=2)
    model = build_model(config)
    data = mujoco.MjData(model)
    track = config.track
    # Red car about to pass the blue one on the bottom straight, as in the paper's Case A.
    for car, (s, lane) in enumerate(((-3.0, LANE_OUTER), (0.5, LANE_OUTER))):
        x, y, yaw = pose_on_track(track, s, lane_center_offset(track, lane))
        set_car_pose(model, data, car, x, y, yaw)
    mujoco.mj_forward(model, data)

    with mujoco.Renderer(model, 540, 960) as renderer:
        camera = mujoco.MjvCamera()
        camera.lookat[:] = [0, 0, 0]
        camera.distance, camera.elevation, camera.azimuth = 27.0, -90.0, 90.0
        renderer.update_scene(data, camera)
        cv2.imwrite(str(out / "track_overhead.png"), renderer.render()[:, :, ::-1])
    with mujoco.Renderer(model, 360, 480) as renderer:
        renderer.update_scene(data, "car0/chase")
        chase = renderer.render()
    with FisheyeRenderer(model, ["car0/fisheye"], FisheyeLens(size=160)) as fisheye:
        image = fisheye.render(data)[0]
    big = cv2.resize(image, (360, 360), interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(out / "fisheye_and_chase.png"), np.hstack([big, chase])[:, :, ::-1])
    cv2.imwrite(str(out / "fisheye_160.png"), image[:, :, ::-1])
    _render_layouts(out)
    print(f"wrote {out}/track_overhead.png, fisheye_and_chase.png, fisheye_160.png, track_layouts.png")


def _render_layouts(out: Path) -> None:
    """The shipped layouts (assets/tracks) from above, side by side, each scaled to the same height."""
    from rc_testbed.world.layout import load_layout, shipped_layouts

    tiles = []
    for name in shipped_layouts():
        config = SceneConfig(n_cars=2, track=load_layout(name))
        model = build_model(config)
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, 0)
        mujoco.mj_forward(model, data)
        with mujoco.Renderer(model, 480, 560) as renderer:
            camera = mujoco.MjvCamera()
            camera.lookat[:] = [0, 0, 0]
            camera.distance, camera.elevation, camera.azimuth = 36.0, -90.0, 90.0
            renderer.update_scene(data, camera)
            tile = renderer.render()
        cv2.putText(tile, name, (12, 32), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2, cv2.LINE_AA)
        tiles.append(tile)
    cv2.imwrite(str(out / "track_layouts.png"), np.hstack(tiles)[:, :, ::-1])


if __name__ == "__main__":
    main()
