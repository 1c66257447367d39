"""`rc-testbed bench`: the fisheye area runs and prints its figures (a smoke test, not a timing)."""

import json
import subprocess
import sys

import pytest


def _bench(area: str, timeout: int) -> subprocess.CompletedProcess:
    """`rc-testbed bench --only AREA --quick --json`, which must succeed."""
    out = subprocess.run(
        [sys.executable, "-m", "rc_testbed", "bench", "--only", area, "--quick", "--json"],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert out.returncode == 0, out.stderr
    return out


@pytest.mark.render
@pytest.mark.slow
def test_fisheye_bench_prints_its_figures_with_the_threaded_baseline():
    out = _bench("fisheye", timeout=300)
    figures = json.loads(out.stdout)
    by_name = {f["name"]: f["value"] for f in figures["figures"]}
    for name in ("fisheye.pinhole_fps", "fisheye.one_mount_fps", "fisheye.two_mounts_fps", "fisheye.cost_ratio"):
        assert by_name[name] > 0, name
    # Five cube faces and a remap cost more than one pinhole frame, and two mounts more than one:
    # a bench that timed the wrong thing (or nothing) would not show it.
    assert by_name["fisheye.cost_ratio"] > 1.0
    assert by_name["fisheye.two_mounts_fps"] < by_name["fisheye.one_mount_fps"] < by_name["fisheye.pinhole_fps"]
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "from rc_testbed.gl import backend_info; i = backend_info(); "
            "print(i.software and i.llvmpipe_threads.strip() == '0')",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    # On llvmpipe under rc_testbed's LP_NUM_THREADS=0 the bench also runs a child with llvmpipe's
    # own raster threads, the baseline of that default; on a GPU there is nothing to compare.
    assert ("fisheye.threaded.one_mount_fps" in by_name) == (probe.stdout.strip() == "True"), probe.stdout
    if "fisheye.threaded.one_mount_fps" in by_name:
        assert by_name["fisheye.threaded.one_mount_fps"] > 0


@pytest.mark.render
@pytest.mark.slow
def test_suite_bench_measures_the_vehicle_interface_against_the_ideal_one():
    out = _bench("suite", timeout=600)
    figures = {f["name"]: f for f in json.loads(out.stdout)["figures"]}
    paper = figures["suite.two_cars_paper_interface_steps_per_s"]
    assert paper["value"] > 0 and "of the ideal interface's" in paper["note"]
    assert figures["suite.closed_loop_cnn3d_paper_steps_per_s"]["value"] > 0


@pytest.mark.slow
def test_backends_bench_compares_ray_with_the_local_backend_on_loopback():
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install -e '.[ray]'")
    out = _bench("backends", timeout=900)
    figures = {f["name"]: f for f in json.loads(out.stdout)["figures"]}
    assert figures["backends.ray_same_bytes"]["value"] == 1.0  # every Ray run wrote the local bytes
    for name in ("local_episode_wall_s", "ray_one_node_two_workers_ratio", "ray_two_nodes_two_workers_ratio"):
        assert figures[f"backends.{name}"]["value"] > 0, name
    # The network rule is stated with every Ray figure.
    assert all(("loopback" in f["note"] or "127.0.0.1" in f["note"]) for n, f in figures.items() if "ray" in n)


@pytest.mark.render
@pytest.mark.slow
def test_teleop_bench_splits_the_tick_into_simulation_rendering_and_the_rest():
    pytest.importorskip("pygame", reason="the teleop bench needs pygame (extra teleop)")
    out = _bench("teleop", timeout=300)
    figures = {f["name"]: f["value"] for f in json.loads(out.stdout)["figures"]}
    for name in ("simulation_ms_per_tick", "chase_render_ms_per_tick", "other_ms_per_tick", "other_ms_p95"):
        assert figures[f"teleop.{name}"] > 0, name
    assert figures["teleop.other_ms_p95"] >= figures["teleop.other_ms_per_tick"] * 0.5
    assert "Hello from the pygame community" not in out.stdout + out.stderr


@pytest.mark.render
@pytest.mark.slow
def test_export_bench_compares_each_format_with_the_hdf5_it_came_from():
    pytest.importorskip("pyarrow", reason="the export bench needs the export extra")
    pytest.importorskip("av", reason="the export bench needs the export extra")
    out = _bench("export", timeout=300)
    figures = {f["name"]: f for f in json.loads(out.stdout)["figures"]}
    for name in ("lerobot_av1", "lerobot_lossless", "tub"):
        assert figures[f"export.{name}_frames_per_s"]["value"] > 0
        assert "of the HDF5's size" in figures[f"export.{name}_kb_per_frame"]["note"]
    # AV1 at crf 22 is far smaller than lossless RGB H.264: a bench that wrote the same thing twice would not show it.
    assert (
        figures["export.lerobot_av1_kb_per_frame"]["value"] < figures["export.lerobot_lossless_kb_per_frame"]["value"]
    )


@pytest.mark.slow
def test_physics_bench_sets_each_task_against_raw_mujoco_on_its_own_model():
    out = _bench("physics", timeout=300)
    figures = {f["name"]: f["value"] for f in json.loads(out.stdout)["figures"]}
    for task in ("lane_keep", "lane_keep_two_cars", "overtake_straight"):
        fraction = figures[f"physics.task.{task}.fraction_of_raw"]
        # The task layer costs something (observations, rewards, the vehicle interface): a bench
        # that timed raw MuJoCo twice, or the task twice, would give 1.
        assert 0.02 < fraction < 0.98, (task, fraction)
        assert figures[f"physics.task.{task}.raw_steps_per_s"] > figures[f"physics.task.{task}.steps_per_s"]
    # Each variant of the loop does less than the one before it, so each is faster; none is free.
    # Only orderings with margins far beyond the quick bench's noise are asserted: the whole task
    # (about 0.62) under the floor without the task's work and under the least Python step (about
    # 0.87), and the least task work (about 0.72) under that floor, whose loop it runs with more in
    # it. The whole task against the least task work, the bench's own finding, is left out: with
    # 3 quick rounds one run of ten reversed them (0.638 against 0.602).
    whole = figures["physics.task.lane_keep.fraction_of_raw"]
    floor = figures["physics.task.lane_keep.no_task_work_fraction_of_raw"]
    assert whole < floor
    assert whole < figures["physics.task.lane_keep.least_python_step_fraction_of_raw"] < 0.98
    assert 0.02 < figures["physics.task.lane_keep.least_task_work_fraction_of_raw"] < floor


@pytest.mark.render
@pytest.mark.slow
def test_vector_bench_sets_two_workers_against_one_env_in_the_same_run():
    out = _bench("vector", timeout=600)
    figures = {f["name"]: f["value"] for f in json.loads(out.stdout)["figures"]}
    for name in (
        "one_env_pixels_steps_per_s",
        "async2_pixels_steps_per_s",
        "async2_blocking_pixels_steps_per_s",  # the polling's baseline, same run
        "gymnasium_async2_pixels_steps_per_s",
        "sync2_pixels_steps_per_s",
    ):
        assert figures[f"vector.{name}"] > 0, name
    # Two workers share one machine's cores: more than twice one env would mean the bench timed nothing.
    assert 0.2 < figures["vector.async2_speedup"] < 2.2
    # The free pair's workers end cleanly (a barrier aborted after the last wait broke them).
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
