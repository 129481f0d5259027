"""ROS 2 bags: an evaluation with record=bag writes each trial as a rosbag2 (MCAP) on the node's topics,
readable by rosbags' own reader, and replaying it gives the recorded plans again."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("rosbags.rosbag2")
pytest.importorskip("cyclonedds")

from omegaconf import OmegaConf  # noqa: E402

from caveat.config import EvalConfig  # noqa: E402
from caveat.deploy.bag import TYPESTORE, recorded_plans, trial_meta  # noqa: E402
from caveat.deploy.replay import main, replay  # noqa: E402
from caveat.errors import BagError, ConfigError, OutputError  # noqa: E402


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
    with pytest.raises(ConfigError, match=r"never overwritten \(choose another out\)"):  # replay's own key
        replay(bag, out=tmp_path / "replay")
    with pytest.raises(SystemExit) as e:  # a user error: one line, exit status 2
        main([str(bag), "polcy=x"])
    assert e.value.code == 2 and "unknown key(s) polcy" in capsys.readouterr().err
    main([str(bag), f"out={tmp_path / 'cli'}"])  # the command line of docs/deployment.md, "Bags"
    assert capsys.readouterr().out == f"wrote {tmp_path / 'cli'}: 6 plans\n"
    np.testing.assert_allclose(recorded_plans(tmp_path / "cli"), plans, atol=1e-5)
    with pytest.raises(ConfigError, match="no decision"):
        replay(bag, out=tmp_path / "none", node={"topics": {"points": "/nothing"}})
    # issue 41: a failed replay used to leave <out> behind, and the corrected rerun was refused ("never overwritten")
    assert not (tmp_path / "none").exists() and not (tmp_path / "none.partial").exists()
    np.testing.assert_allclose(replay(bag, out=tmp_path / "none")[1], plans, atol=1e-5)


def _small_bag(path, steps=4):
    """A bag of odometry and scans, written by caveat's writer (no policy, no simulator)."""
    from caveat.deploy.bag import BagWriter
    from caveat.deploy.ros2 import msgs as M

    b = BagWriter(path)
    for k in range(steps):
        head = M.Header(M.stamp(k), "odom")
        b.write("/odom", M.odometry_msg(np.array([k, 0, 1.2, 1, 0, 0, 0.0]), head), k)
        b.write("/os2/points", M.cloud_msg(np.ones((100, 3)), head), k)
    b.close()
    return path


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
def test_a_killed_recording_is_left_partial_refused_by_replay_and_replaced_by_the_rerun(tmp_path, capsys):
    """Issue 41: kill -9 during record=bag used to leave trial folders without metadata.yaml (replay: "not a
    rosbag2 folder") that blocked the rerun ("a bag is never overwritten"). Now a bag is written into
    <bag>.partial/ and renamed when it closes; the rerun of the same command keeps the bags it finished
    and records the killed one again."""
    from rosbags.rosbag2 import Reader

    cmd = [sys.executable, "-m", "caveat.eval", "env=complex_topology_test", "planner=random_walk", "record=bag",
           "layouts=1", "starts=2", "max_steps=60", "workers=1", "progress=false", "trial_plots=0",
           f"out_dir={tmp_path / 'eval'}"]
    bags = tmp_path / "eval" / "bags" / "random_walk"
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while not ((bags / "trial_000" / "metadata.yaml").is_file() and list(bags.glob("trial_001*"))):
        assert p.poll() is None and time.monotonic() < deadline, "the evaluation ended before it was killed"
        time.sleep(0.005)
    os.killpg(p.pid, signal.SIGKILL)  # while it records trial 1
    p.wait()
    killed = bags / "trial_001.partial"
    assert killed.is_dir() and not (bags / "trial_001").exists()
    with pytest.raises(BagError, match=r"trial_001\.partial is a recording that was interrupted"):
        replay(bags / "trial_001")
    with pytest.raises(SystemExit) as e:
        main([str(killed)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.startswith(f"error: {killed} is a recording that was interrupted")
    kept = next((bags / "trial_000").glob("*.mcap")).stat()

    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)  # the same command again
    assert again.returncode == 0, again.stderr[-2000:]
    assert sorted(p.name for p in bags.iterdir()) == ["trial_000", "trial_001"]
    assert next((bags / "trial_000").glob("*.mcap")).stat().st_mtime_ns == kept.st_mtime_ns  # kept as it was
    with Reader(bags / "trial_001") as r:
        counts = {t: i.msgcount for t, i in r.topics.items()}
    assert counts["/caveat/trial"] == 1 and counts["/odom"] == counts["/caveat/plan"] > 0
    assert trial_meta(bags / "trial_001")["trial"] == 1


def test_damaged_bags_and_unwritable_outputs_are_one_line_errors(tmp_path, capsys):
    """Issue 41: a damaged bag given to replay raised rosbags' ReaderError (or a YAML or Unicode error) with
    its traceback; an unwritable record_dir gave a NotADirectoryError traceback."""
    from caveat.eval.run import evaluate

    good = _small_bag(tmp_path / "good")
    for what in ("metadata", "storage"):  # torn YAML (rosbags: ReaderError), a truncated MCAP file
        bag = _small_bag(tmp_path / what)
        if what == "metadata":
            (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
        else:
            mcap = next(bag.glob("*.mcap"))
            mcap.write_bytes(mcap.read_bytes()[:3000])
        with pytest.raises(SystemExit) as e:
            main([str(bag)])
        err = capsys.readouterr().err
        assert e.value.code == 2 and err.startswith(f"error: {bag} is damaged and cannot be read ("), err
        assert len(err.splitlines()) == 1 and not (tmp_path / f"{what}_replay").exists()
    assert trial_meta(good) is None  # the undamaged bag reads (not one of caveat's trials)

    (tmp_path / "a_file").write_text("")
    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig), {
        "env": {"family": "complex_topology_test"}, "planner": "random_walk", "layouts": 1, "starts": 1,
        "max_steps": 3, "workers": 1, "progress": False, "trial_plots": 0, "record": "bag",
        "out_dir": str(tmp_path / "eval"), "record_dir": str(tmp_path / "a_file" / "bags")}))
    with pytest.raises(OutputError, match=r"record_dir .*a_file/bags/random_walk cannot be written \(Not a directory"):
        evaluate(c)

    # a full disk while recording (the file-size limit: EFBIG, as ENOSPC would be): OSError's traceback before
    import resource

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))

    p = subprocess.run([sys.executable, "-m", "caveat.eval", "env=complex_topology_test", "planner=random_walk",
                        "record=bag", "layouts=1", "starts=1", "max_steps=30", "workers=1", "progress=false",
                        "trial_plots=0", f"out_dir={tmp_path / 'full'}"], capture_output=True, text=True,
                       preexec_fn=small_files, timeout=600)
    bag = tmp_path / "full" / "bags" / "random_walk" / "trial_000"
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.splitlines()[-1].startswith(f"error: cannot write the bag {bag} (File too large)")
    assert not bag.exists() and bag.with_name("trial_000.partial").is_dir()  # never a bag that looks finished


def test_bags_are_written_in_metadata_version_8_that_humble_and_iron_parse(tmp_path):
    """Issue 41: rosbags' default metadata version 9 writes offered_qos_profiles as a YAML list ([]), which the
    metadata parser of ROS 2 Humble and Iron (rosbag2_storage/yaml.hpp) rejects: it reads a string there
    (from version 4 on), and "bad conversion" ends `ros2 bag info` and `ros2 bag play`."""
    import yaml
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    def humble_decode(metadata):  # yaml.hpp's convert<BagMetadata>::decode, with yaml-cpp's as<T> checks
        def scalar(node, t=str):
            if node is None or isinstance(node, (list, dict)) or (t is int and not isinstance(node, int)):
                raise TypeError(f"bad conversion: {node!r} as {t.__name__}")
            return node

        info = metadata["rosbag2_bagfile_information"]
        version = scalar(info["version"], int)
        scalar(info["storage_identifier"])
        scalar(info["duration"]["nanoseconds"], int)
        scalar(info["starting_time"]["nanoseconds_since_epoch"], int)
        scalar(info["message_count"], int)
        for topic in info["topics_with_message_count"]:
            scalar(topic["message_count"], int)
            tm = topic["topic_metadata"]
            for key in ("name", "type", "serialization_format", "offered_qos_profiles"):
                scalar(tm[key])
            if version >= 7:
                scalar(tm["type_description_hash"])
        for f in info["relative_file_paths"]:
            scalar(f)
        for key in ("compression_format", "compression_mode"):
            scalar(info[key])
        for f in info["files"]:
            scalar(f["path"])
            scalar(f["message_count"], int)
        if version >= 6:
            assert info["custom_data"] is None or isinstance(info["custom_data"], dict)
        if version >= 8:
            scalar(info["ros_distro"])
        return version

    bag = _small_bag(tmp_path / "bag")
    assert humble_decode(yaml.safe_load((bag / "metadata.yaml").read_text())) == 8
    with Reader(bag) as r:  # rosbags (and Jazzy) read it as well
        assert {t: i.msgcount for t, i in r.topics.items()} == {"/odom": 4, "/os2/points": 4}

    v9 = Writer(tmp_path / "v9", version=9, storage_plugin=StoragePlugin.MCAP)  # what caveat used to write
    v9.open()
    v9.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=TYPESTORE)
    v9.close()
    with pytest.raises(TypeError, match="bad conversion"):
        humble_decode(yaml.safe_load((tmp_path / "v9" / "metadata.yaml").read_text()))
