import json
import subprocess
import sys

KEYS = {"lidar_rays_per_s", "mujoco_multiray_rays_per_s", "lidar_speedup_vs_mj_multiRay", "camera_fps",
        "env_steps_per_s", "fps_ms", "fps_naive_ms", "free_space_ms", "free_space_unbinned_ms", "machine"}


def test_sim_bench_prints_one_json_object_with_baselines():
    out = subprocess.run([sys.executable, "-m", "caveat.bench", "sim", "--json", "--repeat", "2"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert set(result) >= KEYS
    for k in KEYS - {"machine"}:
        assert result[k] > 0  # measured, not asserted against a target: timings are not tests
    try:
        import embreex  # noqa: F401
    except ImportError:
        return
    for k in ("embree_rays_per_s", "mesh_embree_rays_per_s", "caveat_vs_embree", "mesh_caveat_vs_embree"):
        assert result[k] > 0, k


def test_collect_bench_pass_records_and_times_its_episodes(monkeypatch):
    from caveat.bench import collect

    assert collect.families() == ["two_rooms", "four_rooms", "complex_topology", "occluded_long_room"]
    monkeypatch.setattr(collect, "families", lambda: ["two_rooms"])
    timers = collect._Timers()
    steps, seconds, episodes = collect._pass({}, 0, timers, max_steps=16)
    assert steps == len(episodes[0].actions) == 16 and seconds > 0
    assert set(timers.seconds) == {"expert", "camera", "lidar", "flight"}
    assert episodes[0].image.shape[1:] == (100, 160)


def test_commands_start_without_diffusers_or_dynamo():
    """The policy's schedulers are caveat.models.diffusion: no command's entry module imports diffusers,
    and none that plans with a policy (evaluation, the demo, DAgger, the shipped-policy loader) imports
    torch._dynamo through it, about 3.7 s of CPU per process; the start-up bench measures what that
    saves. (Training's optimizer, torch.optim, imports torch._dynamo itself.)"""
    from caveat.bench.startup import _import_cost

    modules = ["caveat.eval.run", "caveat.demo", "caveat.dagger", "caveat.inference.pretrained",
               "caveat.train.trainer"]
    code = ("import sys; " + "; ".join(f"import {m}" for m in modules) + "; from caveat.inference.pretrained "
            "import load_policy; load_policy('caveat-small')"
            "; bad = [m for m in ('diffusers', 'torch._dynamo') if m in sys.modules]; assert not bad, bad")
    cpu, wall = _import_cost(code)
    assert cpu > 0 and wall > 0
