"""Vector environments and flat observations for learners (rc_testbed/suite/gym_adapter.py, wrappers.py).

What Gymnasium promises about vector envs, checked on the installed version: how
`make_vec` starts its workers, which seed each sub-environment gets, what the step
after an episode's end returns (next-step autoreset), and that a seed and a list
of actions give the same observations twice, sync or async.
"""

import functools
import multiprocessing
import os
import threading
import time
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv
from vector_toys import InfoToyEnv

from rc_testbed import suite
from rc_testbed.suite import gym_adapter, inline_vector
from rc_testbed.suite.inline_vector import InlineAsyncVectorEnv, SpinningPipe
from rc_testbed.suite.wrappers import FlatState, flatten_state, state_layout

LANE_KEEP = "rc_testbed/LaneKeep-v1"
SHORT = {"time_limit_s": 0.2}  # 5 control steps: episodes end inside a test
SINGLE_AGENT_TASKS = suite.ALL_TASKS


def actions(steps, num_envs, seed=0):
    """The same random [steering, throttle] batches for every run that asks with the same seed."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(-1, 1, (steps, num_envs, 2)) * [0.3, 1.0]).astype(np.float32)


def vector_trace(envs, seed, batches):
    obs, _ = envs.reset(seed=seed)
    trace = [obs]
    for batch in batches:
        obs, *_ = envs.step(batch)
        trace.append(obs)
    envs.close()
    return trace


def assert_same_observations(a, b):
    assert len(a) == len(b)
    for first, second in zip(a, b):
        assert first.keys() == second.keys()
        for name in first:
            np.testing.assert_array_equal(first[name], second[name], err_msg=name)


# ----- starting the workers ---------------------------------------------------------


def test_make_vec_without_a_mode_steps_env_0_here_and_the_rest_in_spawned_workers():
    envs = gymnasium.make_vec(LANE_KEEP, num_envs=3, task_kwargs=SHORT)
    try:
        assert isinstance(envs, InlineAsyncVectorEnv) and envs.num_envs == 3
        assert envs.context == "spawn" and len(envs.processes) == 2
        assert all(isinstance(p, multiprocessing.context.SpawnProcess) for p in envs.processes)
        obs, info = envs.reset(seed=0)
        assert obs["pose"].shape == (3, 3) and list(info["status"]) == ["running"] * 3
        envs.set_attr("probe", [1, 2, 3])  # sub-environment i gets value i, in this process or a worker
        assert envs.get_attr("probe") == (1, 2, 3)
    finally:
        envs.close()
    plain = gymnasium.make_vec(LANE_KEEP, num_envs=2, inline=False, task_kwargs=SHORT)
    try:
        assert isinstance(plain, AsyncVectorEnv) and len(plain.processes) == 2
        assert all(isinstance(p, multiprocessing.context.SpawnProcess) for p in plain.processes)
        obs, info = plain.reset(seed=0)
        assert obs["pose"].shape == (2, 3) and list(info["status"]) == ["running", "running"]
        obs, reward, terminated, truncated, info = plain.step(np.zeros((2, 2), dtype=np.float32))
        assert reward.shape == (2,) and terminated.dtype == np.bool_ and truncated.dtype == np.bool_
    finally:
        plain.close()


def test_vector_keywords_pass_through_the_vector_entry_point():
    envs = gymnasium.make_vec(LANE_KEEP, num_envs=2, context="forkserver", autoreset_mode="SameStep", flat_state=True)
    try:
        assert envs.context == "forkserver"
        assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
        assert envs.single_observation_space == gymnasium.spaces.Box(-np.inf, np.inf, (7,), np.float32)
    finally:
        envs.close()


def test_a_pixel_env_made_in_a_forked_process_warns_and_one_made_here_does_not():
    def make_and_report(queue):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            gym_adapter.RCGymEnv("track", "lane_keep", {"pixels": True}).close()
        queue.put([str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)])

    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=make_and_report, args=(queue,))
    child.start()
    messages = queue.get(timeout=120)
    child.join(timeout=60)
    assert len(messages) == 1 and "spawn" in messages[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        gym_adapter.RCGymEnv("track", "lane_keep", {"pixels": True}).close()


# ----- seeds --------------------------------------------------------------------------


@pytest.mark.parametrize("domain,task", SINGLE_AGENT_TASKS)
def test_reset_with_a_seed_reseeds_the_task_whatever_ran_before(domain, task):
    name = gym_adapter.env_id(domain, task)
    batches = actions(10, 1)[:, 0]

    def trajectory(env):
        obs, _ = env.reset(seed=7)
        trace = [obs]
        for action in batches:
            obs, _, terminated, truncated, _ = env.step(action)
            trace.append(obs)
            if terminated or truncated:
                break
        return trace

    used = gymnasium.make(name, task_kwargs={"random": 1})
    used.reset(seed=3)
    for action in actions(20, 1, seed=5)[:, 0]:
        used.step(action)
    fresh = gymnasium.make(name)
    assert_same_observations(trajectory(used), trajectory(fresh))
    # Seed 7 starts the episode that the suite's random=7 starts with.
    timestep = suite.load(domain, task, task_kwargs={"random": 7}).reset()
    np.testing.assert_array_equal(fresh.reset(seed=7)[0]["pose"], timestep.observation["pose"])
    used.close()
    fresh.close()


def test_reset_with_a_seed_also_redraws_domain_randomisation():
    def friction_after_reset(env, seed):
        env.reset(seed=seed)
        return env.unwrapped.dm_env.physics.model.geom_friction[:, 0].copy()

    env = gymnasium.make(LANE_KEEP, task_kwargs={"randomization": True})
    first = friction_after_reset(env, 4)
    friction_after_reset(env, 5)
    np.testing.assert_array_equal(friction_after_reset(env, 4), first)
    env.close()


def test_sub_env_i_gets_seed_plus_i_and_runs_repeat_exactly_sync_or_async():
    seed, batches = 11, actions(12, 2)
    sync_a = vector_trace(gymnasium.make_vec(LANE_KEEP, 2, vectorization_mode="sync", task_kwargs=SHORT), seed, batches)
    sync_b = vector_trace(gymnasium.make_vec(LANE_KEEP, 2, vectorization_mode="sync", task_kwargs=SHORT), seed, batches)
    spawned = gymnasium.make_vec(
        LANE_KEEP, 2, vectorization_mode="async", vector_kwargs={"context": "spawn"}, task_kwargs=SHORT
    )
    async_ = vector_trace(spawned, seed, batches)
    assert_same_observations(sync_a, sync_b)
    assert_same_observations(sync_a, async_)  # 12 steps: across two autoresets as well
    for i in range(2):
        single = gymnasium.make(LANE_KEEP, task_kwargs=SHORT)
        obs, _ = single.reset(seed=seed + i)
        for name in obs:
            np.testing.assert_array_equal(sync_a[0][name][i], obs[name], err_msg=name)
        single.close()
    assert not np.allclose(sync_a[0]["pose"][0], sync_a[0]["pose"][1])


def full_trace(envs, seed, batches):
    """Everything reset and step return, in order."""
    trace = [envs.reset(seed=seed)]
    trace += [envs.step(batch) for batch in batches]
    envs.close()
    return trace


def assert_same_info(a, b, where):
    assert list(a) == list(b) or set(a) == set(b), where
    for key in a:
        if isinstance(a[key], dict):
            assert_same_info(a[key], b[key], f"{where}/{key}")
        elif a[key].dtype == object and any(isinstance(v, dict) for v in a[key]):  # final_obs: one dict an env
            assert len(a[key]) == len(b[key]), f"{where}/{key}"
            for i, (x, y) in enumerate(zip(a[key], b[key])):
                assert (x is None) == (y is None), f"{where}/{key}[{i}]"
                if x is not None:
                    assert_same_observations([x], [y])
        else:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{where}/{key}")
            assert a[key].dtype == b[key].dtype, f"{where}/{key}"


@pytest.mark.parametrize(("autoreset_mode", "spin_s"), [("NextStep", 0.0), ("SameStep", 0.002)])
def test_the_inline_vector_env_returns_what_gymnasiums_async_env_returns(autoreset_mode, spin_s):
    """Observations, rewards, terminations and infos (values, dtypes, masks), across autoresets;
    with blocking waits and with spinning ones (the workers then run Gymnasium's loop on a SpinningPipe)."""
    seed, batches = 7, actions(12, 3, seed=4)
    kwargs = {"task_kwargs": SHORT, "autoreset_mode": autoreset_mode}
    inline_envs = gymnasium.make_vec(LANE_KEEP, 3, spin_s=spin_s, **kwargs)
    assert inline_envs.spin_s == spin_s
    inline = full_trace(inline_envs, seed, batches)
    plain = full_trace(gymnasium.make_vec(LANE_KEEP, 3, inline=False, **kwargs), seed, batches)
    for t, (a, b) in enumerate(zip(inline, plain)):
        assert len(a) == len(b)
        assert_same_observations([a[0]], [b[0]])
        for k in range(1, len(a) - 1):  # rewards, terminated, truncated
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"step {t}, item {k}")
            assert a[k].dtype == b[k].dtype
        assert_same_info(a[-1], b[-1], f"step {t}")
    assert any(step[3].any() for step in inline[1:])  # the 12 steps crossed an episode's end


@pytest.mark.parametrize("autoreset_mode", ["NextStep", "SameStep"])
def test_infos_some_envs_lack_are_batched_as_gymnasium_batches_them(autoreset_mode):
    """Keys only some sub-environments return, nested dicts, the first env's dtype (a float cast to int)."""
    per_env = [{"a": 1, "n": {"x": 2}}, {"b": "late"}, {"a": 3.5, "n": {"x": 4}, "b": "end"}]
    env_fns = [functools.partial(InfoToyEnv, info, ends_at=2 + i) for i, info in enumerate(per_env)]
    batches = np.zeros((5, 3, 2), np.float32)
    inline = full_trace(InlineAsyncVectorEnv(env_fns, autoreset_mode=autoreset_mode, spin_s=0.002), 0, batches)
    plain = full_trace(AsyncVectorEnv(env_fns, context="spawn", autoreset_mode=autoreset_mode), 0, batches)
    for t, (a, b) in enumerate(zip(inline, plain)):
        assert_same_info(a[-1], b[-1], f"call {t}")
    assert inline[1][-1]["a"].dtype == np.int64 and inline[1][-1]["a"][2] == 3


def test_inline_vector_env_refuses_a_wrong_number_of_seeds():
    envs = gymnasium.make_vec(LANE_KEEP, 2, task_kwargs=SHORT)
    try:
        with pytest.raises(ValueError, match="needs 2 seeds"):
            envs.reset(seed=[1, 2, 3])
        obs, _ = envs.reset(seed=[5, None])
        single = gymnasium.make(LANE_KEEP, task_kwargs=SHORT)
        first, _ = single.reset(seed=5)
        np.testing.assert_array_equal(obs["pose"][0], first["pose"])
        single.close()
    finally:
        envs.close()


def test_a_bad_action_raises_the_tasks_error_and_close_still_returns():
    envs = gymnasium.make_vec(LANE_KEEP, 2, task_kwargs=SHORT)
    envs.reset(seed=0)
    try:
        # Env 0 fails here while env 1's step is pending in its worker: the error is the task's own.
        with pytest.raises(ValueError, match="action must have shape"):
            envs.step(np.zeros((2, 3), dtype=np.float32))
    finally:
        envs.close()
    assert envs.closed


def test_reset_masks_reset_only_their_envs_as_gymnasiums_async_env_does():
    """Masks whose True entries fall in one half only (the worker half or env 0) included."""
    batches = actions(3, 3, seed=9)
    kwargs = {"task_kwargs": {"time_limit_s": 10.0}, "autoreset_mode": "Disabled"}
    inline = gymnasium.make_vec(LANE_KEEP, 3, **kwargs)
    plain = gymnasium.make_vec(LANE_KEEP, 3, inline=False, **kwargs)
    try:
        for envs in (inline, plain):
            envs.reset(seed=3)
            for batch in batches:
                envs.step(batch)
        for mask in ([True, False, False], [False, True, True], [False, False, True]):
            options = {"reset_mask": np.array(mask)}
            a, b = inline.reset(options=options), plain.reset(options=options)
            assert_same_observations([a[0]], [b[0]])
            assert_same_info(a[1], b[1], f"mask {mask}")
        with pytest.raises(ValueError, match="at least one True"):
            inline.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
    finally:
        inline.close()
        plain.close()


def test_a_failing_reset_of_env_0_leaves_the_workers_ready():
    envs = gymnasium.make_vec(LANE_KEEP, 2, task_kwargs=SHORT)
    try:
        with pytest.raises(Exception, match="greater or equal to zero"):
            envs.reset(seed=[-1, 5])  # env 0 fails here while the worker resets env 1
        obs, _ = envs.reset(seed=[0, 1])  # and the worker's reset was collected: no "pending call"
        assert obs["pose"].shape == (2, 3)
    finally:
        envs.close()


def test_close_passes_terminate_to_the_workers():
    envs = gymnasium.make_vec(LANE_KEEP, 2, task_kwargs=SHORT)
    envs.reset(seed=0)
    workers = list(envs.processes)
    envs.close(terminate=True)
    for process in workers:
        process.join(timeout=30)
        assert not process.is_alive()


# ----- waiting without sleeping ---------------------------------------------------------


def test_a_spinning_pipe_receives_what_is_sent_before_and_after_its_spin_ends():
    ours, theirs = multiprocessing.Pipe()
    pipe = SpinningPipe(ours, spin_s=0.01)
    theirs.send("now")
    assert pipe.recv() == "now"
    threading.Timer(0.1, theirs.send, args=("later",)).start()  # after the spin: recv blocks, then returns
    assert pipe.recv() == "later"
    pipe.send("back")  # everything else is the pipe's own
    assert theirs.recv() == "back"


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="reads CPU times from /proc (Linux)")
def test_an_idle_worker_spins_for_spin_s_and_then_sleeps():
    env_fns = [functools.partial(InfoToyEnv, {})] * 2
    for spin_s, busy in ((0.002, False), (1.0, True)):
        envs = InlineAsyncVectorEnv(env_fns, spin_s=spin_s)
        try:
            envs.reset(seed=0)
            envs.step(np.zeros((2, 2), np.float32))
            worker = envs.processes[0].pid
            before = _cpu_s(worker)
            time.sleep(0.5)  # no action comes: the worker polls for spin_s, then blocks
            used = _cpu_s(worker) - before
        finally:
            envs.close()
        assert (used > 0.2) if busy else (used < 0.1), (spin_s, used)


def test_spin_s_defaults_to_spinning_only_with_a_core_per_process(monkeypatch):
    monkeypatch.setattr(inline_vector, "available_cores", lambda: 2)
    assert inline_vector.resolve_spin_s(None, 2) == inline_vector.DEFAULT_SPIN_S
    assert inline_vector.resolve_spin_s(None, 3) == 0.0
    assert inline_vector.resolve_spin_s(0.01, 3) == 0.01
    with pytest.raises(ValueError, match="spin_s must be >= 0"):
        inline_vector.resolve_spin_s(-1, 2)
    with pytest.raises(ValueError, match="applies to the inline vector env"):
        gymnasium.make_vec(LANE_KEEP, 2, inline=False, spin_s=0.01)


# ----- autoreset ----------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_the_step_after_an_episode_ends_returns_the_reset_observation(mode):
    """Gymnasium's default next-step autoreset, as the module docstring states it."""
    seed, batches = 20, actions(6, 2)
    vector_kwargs = {"context": "spawn"} if mode == "async" else {}
    envs = gymnasium.make_vec(LANE_KEEP, 2, vectorization_mode=mode, vector_kwargs=vector_kwargs, task_kwargs=SHORT)
    assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    envs.reset(seed=seed)
    steps = [envs.step(batch) for batch in batches]
    envs.close()
    for _, _, terminated, truncated, _ in steps[:4]:
        assert not terminated.any() and not truncated.any()
    obs, reward, terminated, truncated, info = steps[4]  # 5 x 40 ms: the time limit
    assert truncated.all() and not terminated.any() and list(info["status"]) == ["time_up", "time_up"]
    obs, reward, terminated, truncated, info = steps[5]  # the action was ignored; the envs reset
    assert not truncated.any() and not terminated.any()
    np.testing.assert_array_equal(reward, [0.0, 0.0])
    np.testing.assert_array_equal(obs["progress"], [[0.0], [0.0]])
    for i in range(2):
        # What sub-env i returns is its own second episode: reset without a seed, continuing seed + i.
        single = gymnasium.make(LANE_KEEP, task_kwargs=SHORT)
        single.reset(seed=seed + i)
        for batch in batches[:5]:
            single.step(batch[i])
        second, _ = single.reset()
        for name in second:
            np.testing.assert_array_equal(obs[name][i], second[name], err_msg=name)
        single.close()


# ----- pixels ---------------------------------------------------------------------------


@pytest.mark.render
@pytest.mark.slow
@pytest.mark.parametrize("mode", ["vector_entry_point", "sync"])
def test_pixel_vector_envs_render_one_fisheye_per_sub_env(mode):
    envs = gymnasium.make_vec(LANE_KEEP, 2, vectorization_mode=mode, task_kwargs={"pixels": True})
    assert isinstance(envs, InlineAsyncVectorEnv if mode == "vector_entry_point" else SyncVectorEnv)
    trace = vector_trace(envs, 0, actions(5, 2))
    images = trace[-1]["fisheye"]
    assert images.shape == (2, 160, 160, 3) and images.dtype == np.uint8
    assert images[:, 80, 80].sum() > 0 and not np.array_equal(images[0], images[1])
    # Sub-env 0 sees what a single env with its seed sees.
    single = gymnasium.make(LANE_KEEP, task_kwargs={"pixels": True})
    obs, _ = single.reset(seed=0)
    np.testing.assert_array_equal(trace[0]["fisheye"][0], obs["fisheye"])
    single.close()


# ----- flat observations ----------------------------------------------------------------


@pytest.mark.parametrize("domain,task", SINGLE_AGENT_TASKS)
def test_flat_state_is_every_state_term_in_key_order_as_float32(domain, task):
    raw = gymnasium.make(gym_adapter.env_id(domain, task))
    flat = gymnasium.make(gym_adapter.env_id(domain, task), flat_state=True)
    raw_obs, _ = raw.reset(seed=2)
    flat_obs, _ = flat.reset(seed=2)
    layout = flat.get_wrapper_attr("layout")
    assert [t.name for t in layout] == sorted(raw_obs)  # no image here: every term, sorted by name
    assert layout[0].start == 0 and all(a.stop == b.start for a, b in zip(layout, layout[1:]))
    assert flat.observation_space.shape == (layout[-1].stop,) and flat_obs.dtype == np.float32
    expected = np.concatenate([np.ravel(raw_obs[name]) for name in sorted(raw_obs)]).astype(np.float32)
    np.testing.assert_array_equal(flat_obs, expected)
    for term in layout:
        term_values = flat_obs[term.start : term.stop].reshape(term.shape)
        np.testing.assert_array_equal(term_values, raw_obs[term.name].astype(np.float32))
    raw.close()
    flat.close()


def test_flat_state_keeps_the_named_terms_and_says_which_exist():
    env = gymnasium.make("rc_testbed/LaneKeepTwoCars-v1", flat_state=["speed", "others", "lateral_offset"])
    assert [t.name for t in env.get_wrapper_attr("layout")] == ["lateral_offset", "others", "speed"]
    assert env.observation_space.shape == (6,)
    env.close()
    with pytest.raises(ValueError, match="state terms are .*heading_error"):
        gymnasium.make(LANE_KEEP, flat_state=["sped"])
    with pytest.raises(TypeError, match="list of term names"):
        gymnasium.make(LANE_KEEP, flat_state="speed")
    with pytest.raises(TypeError, match="Dict observation space"):
        FlatState(FlatState(gym_adapter.RCGymEnv("track", "lane_keep")))


def test_flat_state_with_pixels_is_a_dict_of_the_state_and_the_image():
    source = gymnasium.spaces.Dict(
        {
            "speed": gymnasium.spaces.Box(-np.inf, np.inf, (1,), np.float64),
            "rangefinder": gymnasium.spaces.Box(0.0, 4.0, (3,), np.float64),
            "fisheye": gymnasium.spaces.Box(0, 255, (8, 8, 3), np.uint8),
        }
    )
    layout = state_layout(source)
    assert [(t.name, t.start, t.stop) for t in layout] == [("rangefinder", 0, 3), ("speed", 3, 4)]
    observation = {"speed": np.array([2.5]), "rangefinder": np.array([1.0, 2.0, 3.0]), "fisheye": np.zeros((8, 8, 3))}
    np.testing.assert_array_equal(flatten_state(observation, layout), np.float32([1.0, 2.0, 3.0, 2.5]))

    class Fake(gymnasium.Env):
        observation_space = source
        action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

    wrapped = FlatState(Fake())
    assert set(wrapped.observation_space.spaces) == {"state", "fisheye"}
    assert wrapped.observation_space["fisheye"] is source["fisheye"]
    state = wrapped.observation_space["state"]
    np.testing.assert_array_equal(state.low, [0.0, 0.0, 0.0, -np.inf])
    np.testing.assert_array_equal(state.high, [4.0, 4.0, 4.0, np.inf])
    out = wrapped.observation(observation)
    assert out["fisheye"] is observation["fisheye"] and out["state"].dtype == np.float32
