"""ROS 2 bags: an evaluation with record=bag writes each trial as a rosbag2 (MCAP) on the node's topics,
readable by rosbags' own reader, and replaying it gives the recorded plans again."""

import numpy as np
import pytest

pytest.importorskip("rosbags.rosbag2")
pytest.importorskip("cyclonedds")

from omegaconf import OmegaConf  # noqa: E402

from caveat.config import EvalConfig  # noqa: E402
from caveat.deploy.bag import recorded_plans, trial_meta  # noqa: E402
from caveat.deploy.replay import main, replay  # noqa: E402
from caveat.errors import ConfigError  # noqa: E402


def test_a_recorded_trial_replays_to_the_same_plans(tmp_path, capsys):
    from rosbags.rosbag2 import Reader

    from caveat.eval.run import evaluate

    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig), {
        "env": {"family": "complex_topology_test"}, "checkpoint": "caveat-small", "layouts": 1, "starts": 1,
        "max_steps": 6, "workers": 1, "progress": False, "trial_plots": 0, "record": "bag",
        "out_dir": str(tmp_path / "eval")}))
    out, summary = evaluate(c)
    bag = out / "bags" / "caveat" / "trial_000"
    import yaml

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap" and list(bag.glob("*.mcap"))
    with Reader(bag) as r:  # rosbags' own reader: ROS 2 message types, 6 steps each
        counts = {t: i.msgcount for t, i in r.topics.items()}
        types = {t: i.msgtype for t, i in r.topics.items()}
    assert counts == {"/caveat/trial": 1, "/os2/points": 6, "/camera/image_mono": 6, "/odom": 6, "/caveat/plan": 6,
                      "/caveat/waypoint": 6}
    assert types["/os2/points"] == "sensor_msgs/msg/PointCloud2" and types["/caveat/plan"] == "nav_msgs/msg/Path"
    meta = trial_meta(bag)
    assert meta["trial"] == 0 and meta["env"] == "complex_topology_test"
    assert meta["checkpoint"].endswith("assets/policies/caveat-small") and len(meta["policy_digest"]) == 16
    plans = recorded_plans(bag)
    assert plans.shape == (6, 8, 4) and np.abs(np.diff(plans[:, 0], axis=0)).max() > 0.05

    again, replayed = replay(bag, out=tmp_path / "replay")
    np.testing.assert_allclose(replayed, plans, atol=1e-5)
    np.testing.assert_allclose(recorded_plans(again), plans, atol=1e-5)
    with pytest.raises(ConfigError, match="never overwritten"):
        replay(bag, out=tmp_path / "replay")
    with pytest.raises(SystemExit) as e:  # a user error: one line, exit status 2
        main([str(bag), "polcy=x"])
    assert e.value.code == 2 and "unknown key(s) polcy" in capsys.readouterr().err
    main([str(bag), f"out={tmp_path / 'cli'}"])  # the command line of docs/deployment.md, "Bags"
    assert capsys.readouterr().out == f"wrote {tmp_path / 'cli'}: 6 plans\n"
    np.testing.assert_allclose(recorded_plans(tmp_path / "cli"), plans, atol=1e-5)
    with pytest.raises(ConfigError, match="no decision"):
        replay(bag, out=tmp_path / "none", node={"topics": {"points": "/nothing"}})
