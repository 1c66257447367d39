"""Smoke test of an installed rc_testbed, run from outside any checkout.

tests/test_packaging.py builds the wheel, installs it into a clean virtual
environment (plain `pip install`, so torch resolves as a user's would: the newest
CUDA build pip offers) and runs this file there. It checks what a wheel user does
first: the task list, one pixel task stepped, the shipped policy driving one frame,
and a torch optimizer created after the GL context (the triton/Mesa crash of
torch's CUDA builds on machines without a GPU).
"""

import subprocess
import sys
from pathlib import Path

import numpy as np

import rc_testbed
from rc_testbed import paths, suite

here = Path(rc_testbed.__file__).resolve()
assert "site-packages" in here.parts, f"rc_testbed imported from {here}, not from the installed wheel"
listing = subprocess.run(
    [sys.executable, "-m", "rc_testbed", "tasks"], check=True, capture_output=True, text=True
).stdout
assert "overtake_straight" in listing and "obstacle_avoid" in listing.replace("-", "_"), listing
assert len(suite.ALL_TASKS) >= 8, suite.ALL_TASKS

env = suite.load("track", "overtake_straight", task_kwargs={"random": 0, "pixels": True})
timestep = env.reset()
for _ in range(5):
    timestep = env.step(np.zeros(env.action_spec().shape))
frame = timestep.observation["fisheye"]
assert frame.dtype == np.uint8 and frame.ndim >= 3 and frame.max() > frame.min(), (frame.shape, frame.dtype)

import torch  # noqa: E402  (after the GL context on purpose: the crash happened in this order)

from rc_testbed.deploy.policies import load_policy  # noqa: E402

policy = load_policy(str(paths.SHIPPED_POLICY))
policy.reset()
steering, throttle = policy.act(timestep.observation, env.physics)
assert -1.0 <= steering <= 1.0 and -1.0 <= throttle <= 1.0, (steering, throttle)
torch.optim.Adam(torch.nn.Linear(2, 2).parameters())
print(
    f"smoke ok: rc_testbed {rc_testbed.__version__} from {here.parent}, torch {torch.__version__}, "
    f"{len(suite.ALL_TASKS)} tasks, fisheye {frame.shape}, shipped policy ({steering:+.2f}, {throttle:+.2f})"
)
