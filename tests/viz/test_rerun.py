"""Rerun recordings, read back with Rerun's own dataframe API (a catalog server on 127.0.0.1)."""

from pathlib import Path

import numpy as np
import pytest

from caveat.config import CollectConfig, EvalConfig, compose
from caveat.data.format import read_episode
from caveat.errors import ConfigError
from caveat.sim.registry import make_scene
from tests.conftest import ROOT

pytest.importorskip("rerun")
pytest.importorskip("datafusion")  # rerun-sdk[catalog]: the dataframe API

pytestmark = pytest.mark.xdist_group("rerun")  # Rerun's catalog server on loopback (conftest CONFLICTS)

SMALL = {"sensors": {"os2": {"columns": 256}}}


def column(table, name):
    return table.column(name).to_pylist()


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    from caveat.expert.collect import collect_family

    out = tmp_path_factory.mktemp("demo") / "two_rooms.h5"
    c = compose(CollectConfig, {"env": {"family": "two_rooms", "max_steps": 12}, "episodes": 1, "seed": 3,
                                "progress": False, "expert": {"demo_noise_p": 0.5}, **SMALL})
    collect_family(c, out)
    return out


def test_a_demonstration_reads_back_with_its_entities_lengths_and_frames(demo, tmp_path, capsys):
    from caveat.viz.__main__ import main
    from caveat.viz.recording import read_recording

    out = tmp_path / "ep.rrd"
    assert main([str(demo), "--episode", "0", "--out", str(out)]) == 0
    ep = read_episode(demo, "demo_0")
    t = read_recording(out)
    n = ep.num_samples
    assert column(t, "step") == list(range(n))
    for entity in ("world/os2:Points3D:positions", "world/plan:LineStrips3D:strips", "camera/image:Image:buffer",
                   "sdf/slice:Image:buffer", "metrics/coverage:Scalars:scalars", "world/uav:Arrows3D:vectors",
                   "world/trajectory:LineStrips3D:strips", "world/waypoint:Points3D:positions"):
        assert sum(v is not None for v in column(t, "/" + entity)) == n, entity
    scene = make_scene("two_rooms", int(ep.attrs["scene_seed"]))
    mesh = column(t, "/world/scene:Mesh3D:vertex_positions")[0]  # static
    assert len(mesh) > 100 and np.abs(np.asarray(mesh)).max() < 100
    # the OS-2 points are placed in the world frame: on the scene's surfaces
    for k in (0, n // 2, n - 1):
        pts = np.asarray(column(t, "/world/os2:Points3D:positions")[k], float)
        assert len(pts) == ep.points.shape[1] and scene.primitives.distance(pts, cap=1.0).max() < 1e-3
    cov = [v[0] for v in column(t, "/metrics/coverage:Scalars:scalars")]
    np.testing.assert_allclose(cov, ep.coverage, atol=1e-4)  # coverage after each step
    strips = column(t, "/world/trajectory:LineStrips3D:strips")
    assert [len(s[0]) for s in strips] == list(range(1, n + 1))  # the path flown so far
    perturbed = column(t, "/events/perturbed:TextLog:text") if "/events/perturbed:TextLog:text" in \
        t.column_names else []
    assert sum(v is not None for v in perturbed) == int((ep.source == 1).sum()) > 0
    doc = column(t, "/trial:TextDocument:text")[0][0]  # Markdown: a table of the plain values
    assert "| episode | `0` |" in doc and f"| steps | `{n}` |" in doc
    dist = read_recording(out, index="distance_cm")
    assert sorted(column(dist, "distance_cm")) == column(dist, "distance_cm")  # a timeline of distance flown
    with pytest.raises(SystemExit):  # a user error: a message, no traceback
        main([str(demo), "--episode", "5"])
    assert "has no episode 5; it holds demo_0" in capsys.readouterr().err


def test_a_recording_opens_with_its_blueprint_each_image_in_its_own_view(demo, tmp_path):
    from caveat.viz.blueprint import VIEWS, read_views
    from caveat.viz.recording import read_recording, record_demo

    out = record_demo(demo, 0, tmp_path / "ep.rrd")
    views = read_views(out)  # the blueprint stored in the file, through Rerun's RRD reader
    assert {name: (v["class"], v["origin"]) for name, v in views.items()} == VIEWS == {
        "scene": ("3D", "world"), "camera": ("2D", "camera"), "SDF slice": ("2D", "sdf"),
        "coverage": ("TimeSeries", "metrics"), "trial": ("TextDocument", "trial"), "events": ("TextLog", "events")}
    assert all(v["contents"] == ["$origin/**"] for v in views.values())
    # each 2-D view holds one image of the recording: the camera is not drawn over the SDF slice
    images = [c.split(":")[0] for c in read_recording(out).column_names if c.endswith(":Image:buffer")]
    assert sorted(images) == ["/camera/image", "/sdf/slice"]
    under = {name: [i for i in images if i.startswith(f"/{views[name]['origin']}/")]
             for name in ("camera", "SDF slice", "scene")}
    assert under == {"camera": ["/camera/image"], "SDF slice": ["/sdf/slice"], "scene": []}
    # the 3-D eye looks at the scene's middle, from outside and above it
    ep = read_episode(demo, "demo_0")
    lo, hi = make_scene("two_rooms", int(ep.attrs["scene_seed"])).bounds
    position, target = (np.asarray(p) for p in views["scene"]["eye"])
    assert np.all((lo[:2] < target[:2]) & (target[:2] < hi[:2])) and position[2] > hi[2]


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
def test_evaluation_trials_record_plans_guidance_and_fallbacks(tmp_path):
    from caveat.eval.run import evaluate
    from caveat.viz.recording import read_recording

    c = compose(EvalConfig, {"env": {"family": "two_rooms"}, "ablation": {"name": "x", "variants": {
        "caveat": {"planner": "caveat"}, "random_walk": {"planner": "random_walk"}}}, "trials": 1, "max_steps": 10,
        "trial_plots": 0, "progress": False, "record": "rerun", "out_dir": str(tmp_path / "ev"),
        "checkpoint": str(ROOT / "assets/policies/caveat-small")})
    _, summary = evaluate(c)
    for name in ("caveat", "random_walk"):
        v = summary["variants"][name]
        t = read_recording(tmp_path / "ev" / "rerun" / name / "trial_000.rrd")
        assert column(t, "step") == list(range(v["steps"]))
        plans = column(t, "/world/plan:LineStrips3D:strips")
        assert all(len(p[0]) == (9 if name == "caveat" else 2) for p in plans)  # the UAV, then the plan
        events = column(t, "/events/fallback:TextLog:text") if "/events/fallback:TextLog:text" in t.column_names \
            else []
        assert sum(e is not None for e in events) == v["fallbacks"], name
        if name == "caveat":
            unguided = [u for u in column(t, "/world/plan_unguided:LineStrips3D:strips") if u]
            assert unguided and all(len(u[0]) == 9 for u in unguided)  # guidance moved some plans
    with pytest.raises(ConfigError, match="record must be"):
        compose(EvalConfig, {"record": "video"})


LAVAPIPE = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"  # Debian's mesa-vulkan-drivers


@pytest.mark.slow  # the viewer renders on the CPU: about 10 s
@pytest.mark.skipif(not Path(LAVAPIPE).exists(), reason="no Vulkan driver (apt-get install mesa-vulkan-drivers)")
def test_the_installed_viewer_draws_a_recording_to_a_picture(demo, tmp_path, monkeypatch):
    from PIL import Image

    from caveat.viz.recording import record_demo
    from caveat.viz.screenshot import screenshot

    monkeypatch.setenv("WGPU_BACKEND", "vulkan")
    monkeypatch.setenv("VK_ICD_FILENAMES", LAVAPIPE)
    out = screenshot(record_demo(demo, 0, tmp_path / "ep.rrd"), tmp_path / "ep.png", size="800x500")
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (500, 800, 3)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 64  # the views drawn, not a black window
    assert not (tmp_path / "ep.raw.png").exists()
