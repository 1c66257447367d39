"""The Ray backend, end to end through the command line, on loopback only.

Every test runs its commands inside a network namespace that holds only `lo`
(tests/loopback.py), so the Ray instances here can talk to nothing but 127.0.0.1.
Each compares with `--backend local` on the same settings: the episode files must be
the same bytes and dataset.json the same apart from its creation time.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import loopback
import pytest

from rc_testbed.data import open_dataset

pytestmark = pytest.mark.slow

RC = [sys.executable, "-m", "rc_testbed"]
# Long enough that a kill lands mid-episode; small frames keep it quick.
COLLECT = "collect --episodes 4 --episode-seconds 3 --seed 5 --plan paper --image-size 48 --no-progress -q"


@pytest.fixture(autouse=True)
def _ray_and_namespace():
    loopback.require_ray()


@pytest.fixture(scope="module")
def local_dataset(tmp_path_factory) -> Path:
    """The reference: the same collection on the local backend."""
    out = tmp_path_factory.mktemp("local") / "ds"
    done = subprocess.run([*RC, *COLLECT.split(), "--out", str(out), "--workers", "2"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return out


def assert_same_dataset(ours: Path, reference: Path) -> None:
    files = sorted(p.name for p in (reference / "episodes").iterdir())
    assert sorted(p.name for p in (ours / "episodes").iterdir()) == files  # no temporaries, no partial files
    for name in files:
        assert (ours / "episodes" / name).read_bytes() == (reference / "episodes" / name).read_bytes(), name
    meta, expected = (json.loads((d / "dataset.json").read_text()) for d in (ours, reference))
    meta.pop("created"), expected.pop("created")
    assert meta == expected


def test_local_ray_instance_records_the_same_bytes_as_the_local_backend(local_dataset, tmp_path):
    out = tmp_path / "ds"
    done = loopback.run(f"$RC {COLLECT} --out {out} --backend ray --workers 2\n", timeout_s=300)
    assert done.returncode == 0, loopback.explain(done)
    assert_same_dataset(out, local_dataset)
    # It verifies as any dataset does (per-column checksums).
    verify = subprocess.run([*RC, "verify", str(out)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_two_node_cluster_on_loopback_records_the_same_bytes(local_dataset, tmp_path):
    out = tmp_path / "ds"
    script = f"""
trap 'ray stop --force >/dev/null 2>&1 || true' EXIT
ray start --head --node-ip-address=127.0.0.1 --port=6390 --num-cpus=1 --include-dashboard=false \
    --disable-usage-stats >/dev/null
ray start --address=127.0.0.1:6390 --node-ip-address=127.0.0.1 --num-cpus=1 >/dev/null
python - <<'EOF'
import ray
ray.init(address="127.0.0.1:6390", logging_level="ERROR")
print("alive nodes:", sum(node["Alive"] for node in ray.nodes()))
EOF
$RC {COLLECT} --out {out} --backend ray --ray-address 127.0.0.1:6390 --workers 2
"""
    done = loopback.run(script, timeout_s=420)
    assert done.returncode == 0, loopback.explain(done)
    assert "alive nodes: 2" in done.stdout
    assert_same_dataset(out, local_dataset)


def test_a_worker_killed_mid_episode_is_retried_and_leaves_no_partial_file(local_dataset, tmp_path):
    out = tmp_path / "ds"
    # Kill the first Ray worker seen running an episode, once, while the job goes on.
    script = f"""
$RC {COLLECT} --out {out} --backend ray --workers 2 &
driver=$!
for i in $(seq 1200); do
    worker=$(pgrep -f '^ray::_ray_task' | head -n 1 || true)
    [ -n "$worker" ] && break
    sleep 0.1
done
sleep 0.5
echo "episodes at the kill: $(episodes_in {out})"
kill -9 "$worker"
wait "$driver"
"""
    done = loopback.run(script, timeout_s=420)
    assert done.returncode == 0, loopback.explain(done)
    at_kill = int(done.stdout.split("episodes at the kill:")[1].split()[0])
    assert at_kill < 4  # the kill landed while episodes were still running
    assert_same_dataset(out, local_dataset)


def test_a_driver_killed_mid_run_resumes_to_the_same_dataset(local_dataset, tmp_path):
    out = tmp_path / "ds"
    script = f"""
$RC {COLLECT} --out {out} --backend ray --workers 2 &
driver=$!
wait_for_episodes {out} 1
kill -9 "$driver"
wait "$driver" || true
echo "episodes after the kill: $(episodes_in {out})"
$RC {COLLECT} --out {out} --backend ray --workers 2
"""
    done = loopback.run(script, timeout_s=420)
    assert done.returncode == 0, loopback.explain(done)
    assert 1 <= int(done.stdout.split("episodes after the kill:")[1].split()[0]) < 4
    assert_same_dataset(out, local_dataset)


def test_ctrl_c_on_the_driver_cancels_the_rest_and_keeps_finished_episodes(local_dataset, tmp_path):
    out = tmp_path / "ds"
    script = f"""
# A background job of a script starts with SIGINT ignored: give the driver a terminal's default.
{sys.executable} -c 'import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); os.execv(sys.argv[1], sys.argv[1:])' \
    {sys.executable} -m rc_testbed {COLLECT} --out {out} --backend ray --workers 1 2>{tmp_path}/stderr &
driver=$!
wait_for_episodes {out} 1
kill -INT "$driver"
status=0; wait "$driver" || status=$?
echo "driver exit: $status"
"""
    done = loopback.run(script, timeout_s=300)
    assert done.returncode == 0, loopback.explain(done)
    assert "driver exit: 130" in done.stdout, loopback.explain(done) + (tmp_path / "stderr").read_text()
    stderr = (tmp_path / "stderr").read_text()
    assert "finished episodes are kept" in stderr and "Traceback" not in stderr
    kept = sorted(p.name for p in (out / "episodes").iterdir())
    assert 1 <= len(kept) < 4 and all(p.startswith("episode_") for p in kept)  # no temporaries
    for name in kept:
        assert (out / "episodes" / name).read_bytes() == (local_dataset / "episodes" / name).read_bytes()


def test_dagger_round_and_evaluation_on_ray_match_the_local_backend(tmp_path):
    """The learner checkpoint goes to the workers as bytes; a round and an evaluation give the local results."""
    from rc_testbed.paths import SHIPPED_POLICY

    data = tmp_path / "local"
    base = "collect --episodes 2 --episode-seconds 1 --seed 2 --plan laps --no-progress -q"
    assert subprocess.run([*RC, *base.split(), "--out", str(data)], capture_output=True).returncode == 0
    shutil.copytree(data, tmp_path / "ray")
    # The learner lives in a folder the workers are told nothing about: they get its bytes.
    learner = tmp_path / "learner" / "best.pt"
    learner.parent.mkdir()
    shutil.copy(SHIPPED_POLICY, learner)
    dagger = f"dagger --policy {learner} --episodes 2 --episode-seconds 1 --plan laps --no-progress"
    evaluate = f"evaluate --policy {learner} --task lane_keep --trials 2 --trial-seconds 2 --no-video --no-progress"
    local = subprocess.run(
        [*RC, *dagger.split(), "--data", str(data), "--workers", "2"], capture_output=True, text=True
    )
    assert local.returncode == 0, local.stderr
    local_eval = subprocess.run(
        [*RC, *evaluate.split(), "--out", str(tmp_path / "eval_local"), "--workers", "2"],
        capture_output=True,
        text=True,
    )
    assert local_eval.returncode == 0, local_eval.stderr
    done = loopback.run(
        f"$RC {dagger} --data {tmp_path / 'ray'} --backend ray --workers 2\n"
        f"$RC {evaluate} --out {tmp_path / 'eval_ray'} --backend ray --workers 2\n",
        timeout_s=600,
    )
    assert done.returncode == 0, loopback.explain(done)
    assert_same_dataset(tmp_path / "ray", data)
    assert len(open_dataset(tmp_path / "ray", load_images=False).episodes) == 4
    ours, reference = (json.loads((tmp_path / d / "results.json").read_text()) for d in ("eval_ray", "eval_local"))
    for results in (ours, reference):
        results.pop("timing")
        results["config"].pop("workers")
        for row in results["per_trial"]:
            row.pop("policy_latency_ms", None)
    assert ours == reference


def test_gpu_tasks_render_on_the_gpu_ray_assigns(tmp_path):
    if shutil.which("nvidia-smi") is None or subprocess.run(["nvidia-smi"], capture_output=True).returncode != 0:
        pytest.skip("no NVIDIA GPU on this machine: --gpus-per-task is checked where one is lent")
    script = f"""
$RC evaluate --policy expert --task lane_keep --trials 2 --trial-seconds 2 --out {tmp_path / "e"} \
    --backend ray --workers 1 --gpus-per-task 1 --no-progress
python - <<'EOF'
import ray
ray.init(address="local", num_gpus=1, _node_ip_address="127.0.0.1", logging_level="ERROR")

@ray.remote(num_gpus=1)
def renderer():
    import os
    from rc_testbed.backends import _ray_task
    from rc_testbed.gl import backend_info
    return _ray_task(lambda job, shared: (os.environ.get("MUJOCO_EGL_DEVICE_ID"), backend_info().renderer), None, None)

print("gpu task:", ray.get(renderer.remote()))
EOF
"""
    done = loopback.run(script, timeout_s=300)
    assert done.returncode == 0, loopback.explain(done)
    line = done.stdout.split("gpu task:")[1]
    assert "llvmpipe" not in line.lower() and "None" not in line.split(",")[0]


def test_the_shared_value_goes_to_the_object_store_once_for_every_task():
    """A checkpoint is sent once per round or evaluation: one ray.put, then only small task arguments."""
    script = """
python - <<'EOF'
import ray
from rc_testbed.backends import Backend, run_jobs

puts = []
real_put = ray.put
ray.put = lambda value, **kw: (puts.append(value), real_put(value, **kw))[1]
shared = b"w" * (20 << 20)  # a 20 MiB "checkpoint"
results = sorted(run_jobs(lambda job, blob: (job, len(blob)), range(8), Backend("ray", workers=2), shared))
print("results", results == [(k, 20 << 20) for k in range(8)], "puts", len(puts), puts[0] is shared)
EOF
"""
    done = loopback.run(script, timeout_s=300)
    assert done.returncode == 0, loopback.explain(done)
    assert "results True puts 1 True" in done.stdout, loopback.explain(done)
