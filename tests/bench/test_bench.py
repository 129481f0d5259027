import json
import math
import subprocess
import sys

KEYS = {"lidar_rays_per_s", "mujoco_multiray_rays_per_s", "lidar_speedup_vs_mj_multiRay", "camera_fps",
        "env_steps_per_s", "fps_ms", "fps_naive_ms", "free_space_ms", "free_space_unbinned_ms", "machine"}
# the decimals each printed number is rounded to (caveat/bench/sim.py): ratios are checked to that
DIGITS = {"lidar_rays_per_s": 0, "mujoco_multiray_rays_per_s": 0, "mujoco_ray_loop_rays_per_s": 0,
          "embree_rays_per_s": 0, "mesh_lidar_rays_per_s": 0, "mesh_mujoco_multiray_rays_per_s": 0,
          "mesh_embree_rays_per_s": 0, "os2_scan_ms": 3, "fps_ms": 3, "fps_naive_ms": 3, "env_step_ms": 2,
          "free_space_ms": 1, "free_space_unbinned_ms": 1}


def assert_quotient(result: dict, key: str, digits: int, num: str, den: str) -> None:
    """``result[key]``, printed to ``digits`` decimals, is ``result[num] / result[den]``, themselves
    rounded as :data:`DIGITS` says (so the slack is the rounding's, not a tolerance on timings)."""
    a, b = result[num], result[den]
    q = a / b
    slack = 0.5 * 10.0 ** -digits + q * (0.5 * 10.0 ** -DIGITS[num] / a + 0.5 * 10.0 ** -DIGITS[den] / b) + 1e-9
    assert abs(result[key] - q) <= slack, (key, result[key], num, a, den, b)


def test_sim_bench_prints_one_json_object_with_baselines():
    """The benchmark's JSON: every rate measured (positive, finite), every printed ratio the quotient of
    the rates or times it prints beside it, the cases it names (the 32 x 1024-beam frame, the
    ~100k-triangle mesh that Embree takes as it is), and Embree's columns (the [embree] extra is part
    of ``make test``). Timings are measured, never asserted against a target."""
    import embreex  # noqa: F401  (installed by make test; a missing extra fails here, it is not skipped)

    out = subprocess.run([sys.executable, "-m", "caveat.bench", "sim", "--json", "--repeat", "2"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert set(result) >= KEYS | set(DIGITS)
    for k in DIGITS.keys() | {"camera_fps", "env_steps_per_s"}:
        assert math.isfinite(result[k]) and result[k] > 0, k
    assert result["scene"].startswith("four_rooms seed 0 (") and "mujoco " in result["machine"]
    assert result["camera"] == "640x400 render -> gray -> 160x100"
    assert 1024 < result["fps_input_points"] <= 32 * 1024  # the returns of one OS-2 frame
    assert result["mesh_triangles"] > 90_000 and result["mesh_embree_triangles"] == result["mesh_triangles"]
    assert result["embree_triangles"] > 12  # the scene's boxes (12 triangles each) and cylinders, triangulated
    # the ratios are the quotients of what is printed beside them
    assert_quotient(result, "lidar_speedup_vs_mj_multiRay", 2, "lidar_rays_per_s", "mujoco_multiray_rays_per_s")
    assert_quotient(result, "lidar_speedup_vs_mj_ray_loop", 1, "lidar_rays_per_s", "mujoco_ray_loop_rays_per_s")
    assert_quotient(result, "caveat_vs_embree", 2, "lidar_rays_per_s", "embree_rays_per_s")
    assert_quotient(result, "embree_vs_mj_multiRay", 2, "embree_rays_per_s", "mujoco_multiray_rays_per_s")
    assert_quotient(result, "fps_speedup", 1, "fps_naive_ms", "fps_ms")
    assert_quotient(result, "free_space_speedup", 1, "free_space_unbinned_ms", "free_space_ms")
    assert_quotient(result, "mesh_lidar_speedup", 2, "mesh_lidar_rays_per_s", "mesh_mujoco_multiray_rays_per_s")
    assert_quotient(result, "mesh_caveat_vs_embree", 2, "mesh_lidar_rays_per_s", "mesh_embree_rays_per_s")
    assert_quotient(result, "mesh_embree_vs_mj_multiRay", 2, "mesh_embree_rays_per_s",
                    "mesh_mujoco_multiray_rays_per_s")
    # a rate and its time are one measurement: frame time x rays/s = the frame's 32 x 1024 beams, and a
    # step's time x steps/s = 1
    rays = result["os2_scan_ms"] * result["lidar_rays_per_s"] / 1e3
    assert abs(rays - 32 * 1024) <= 32 * 1024 * (0.5e-3 / result["os2_scan_ms"] + 0.5 / result["lidar_rays_per_s"])
    steps = result["env_steps_per_s"] * result["env_step_ms"] / 1e3
    assert abs(steps - 1) <= 0.05 / result["env_steps_per_s"] + 0.005 / result["env_step_ms"] + 1e-9


def test_collect_bench_pass_records_and_times_its_episodes(monkeypatch):
    from caveat.bench import collect

    assert collect.families() == ["two_rooms", "four_rooms", "complex_topology", "occluded_long_room"]
    monkeypatch.setattr(collect, "families", lambda: ["two_rooms"])
    timers = collect._Timers()
    steps, seconds, episodes = collect._pass({}, 0, timers, max_steps=16)
    assert steps == len(episodes[0].actions) == 16 and seconds > 0
    assert set(timers.seconds) == {"expert", "camera", "lidar", "flight"}
    assert episodes[0].image.shape[1:] == (100, 160)


def test_collect_bench_family_case_times_that_family_against_four_rooms():
    from caveat.bench import collect

    out = collect._family_case("two_rooms", 0, max_steps=8)
    assert out["episodes"].startswith("one two_rooms episode (8 recorded steps) and one four_rooms episode (8)")
    assert out["steps_per_s"] > 0 and out["four_rooms_steps_per_s"] > 0
    a, b = out["steps_per_s"], out["four_rooms_steps_per_s"]  # each rounded to 0.1, the ratio to 0.01
    assert abs(out["ratio_to_four_rooms"] - a / b) <= 0.005 + a / b * (0.05 / a + 0.05 / b) + 1e-9
    assert 0 < out["camera_share_pct"] < 100 and 0 < out["expert_share_pct"] < 100


def test_commands_start_without_diffusers_or_dynamo():
    """The policy's schedulers are caveat.models.diffusion: no command's entry module imports diffusers,
    and none that plans with a policy (evaluation, the demo, DAgger, the shipped-policy loader) imports
    torch._dynamo through it, about 3.7 s of CPU per process; the start-up bench measures what that
    saves. (Training's optimizer, torch.optim, imports torch._dynamo itself.)"""
    from caveat.bench.startup import _import_cost

    modules = ["caveat.eval.run", "caveat.demo", "caveat.dagger", "caveat.inference.pretrained",
               "caveat.train.trainer"]
    code = ("import sys; " + "; ".join(f"import {m}" for m in modules)
            + "; import caveat; caveat.load_policy('caveat-small')"
            "; bad = [m for m in ('diffusers', 'torch._dynamo') if m in sys.modules]; assert not bad, bad")
    cpu, wall = _import_cost(code)
    assert cpu > 0 and wall > 0


def test_the_evaluation_bench_times_each_part_and_its_baseline_flies_the_same_trials():
    """``caveat.bench.evaluation``'s machinery on two short expert trials: the clock sees the planner,
    the forward scan, the coverage and the flight but no OS-2 scan or camera (the expert reads
    neither), its baseline computes both, the records agree, and the patched methods are restored."""
    from omegaconf import OmegaConf

    from caveat.bench.evaluation import TIMING_KEYS, _fly
    from caveat.config import EvalConfig
    from caveat.eval import adapters
    from caveat.sim.world import World

    cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig), {
        "sensors": {"os2": {"columns": 256}}, "env": {"family": "two_rooms"}, "max_steps": 15, "seed": 4}))
    real = World.scan_os2
    fast, seconds, parts = _fly(cfg, "expert", 2, None)
    slow, _, every = _fly(cfg, "expert", 2, None, every_sensor=True)
    assert seconds > 0 and {"planner", "forward_scan", "coverage", "flight"} <= set(parts)
    assert "os2" not in parts and "camera" not in parts
    assert every["os2"] > 0 and every["camera"] > 0  # the baseline calls both (the camera disabled, as in workers)
    assert [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in fast] == \
        [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in slow]
    assert World.scan_os2 is real and adapters.planner_class("expert").reads == ()
