"""The planner as a ROS 2 node over DDS (docs/deployment.md, "ROS 2").

:class:`PlannerNode` holds the latest scan, image and odometry with the (monotonic) time each
arrived, and once per decision (every ``period`` s, or on each new odometry message with
``trigger=odometry``) either plans from them or, when an input is missing or older than
``stale_periods`` periods, publishes a hover at the current pose and logs why: never a plan from
stale data. A message that cannot be read (a cloud without x, y, z float32 fields, an image of an
unsupported encoding, a non-unit quaternion) is logged and skipped; an image the planner would refuse
(smaller than its image encoder takes) gives a hover that names it, instead of being resized. Outputs
carry the stamp of the odometry they were planned from, in ``frame_id``.

Odometry stamps must follow each other: a message older than the latest accepted one, or stamped
more than ``future_tolerance`` s ahead of it plus the node's clock time since it arrived (a glitch
from the future), is out of line: skipped and counted (:attr:`PlannerNode.out_of_line`). So one
bad stamp cannot lock the node out. ``resync_after`` consecutive out-of-line messages that are in
line with each other (a restarted simulator, a clock that jumped, a glitch that came first) become
the new timeline (:attr:`PlannerNode.resyncs`).

Observation shapes: a cloud of exactly the policy's N points is used as it is (the simulator
bridge sends the simulator's own samples); any other cloud is reduced to N by farthest-point
sampling, as the simulator samples an OS-2 scan, after a stride thins one of more than
:data:`FPS_MAX` points to that many. An image of another size than the policy's is
resized (area filter).

Stalls (issue 41): clouds are read and reduced on their own thread (:meth:`PlannerNode.start_ingest`),
newest only, so the decision loop keeps its period while a big cloud arrives; a scan that goes stale
meanwhile gives a hover that says a cloud is being reduced. Every decision is also reported on the
``status`` topic (``plan`` or ``hover: <reason>``). :meth:`PlannerNode.warm_up` runs the planner
once before the node reads anything, so that its first decision is not a cold one.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import numpy as np

from caveat.config import Ros2NodeConfig
from caveat.deploy.ros2 import msgs as M
from caveat.deploy.ros2.dds import CLOUD_QOS, COMMAND_QOS, SENSOR_QOS, participant, reader, take, take_raw, writer
from caveat.errors import ObservationError, PlanError
from caveat.geometry.fps import farthest_point_sample
from caveat.geometry.transforms import quat_to_yaw
from caveat.inference.receding_horizon import check_image_size

log = logging.getLogger("caveat.deploy.ros2")

# a cloud of more points is thinned by a stride to this many before farthest-point sampling: FPS to
# 1024 takes 0.16 s from 65,536 points (four OS-2 frames), 10 s from 4 M on this CPU (docs/deployment.md)
FPS_MAX = 65_536


@dataclass
class Latest:
    value: object = None
    received: float = -np.inf  # monotonic s
    stamp: M.Time | None = None
    refused: str = ""  # why the planner cannot take it (the node hovers, naming it)


class PlannerNode:
    """Inputs in (:meth:`on_points`, :meth:`on_image`, :meth:`on_odometry`), decisions out
    (:meth:`decide`), transport-free; :meth:`attach` connects it to DDS readers and writers."""

    def __init__(self, c: Ros2NodeConfig, planner, clock=time.monotonic) -> None:
        self.c, self.planner, self.clock = c, planner, clock
        self.points, self.image, self.odometry = Latest(), Latest(), Latest()
        data = getattr(planner.policy, "checkpoint", {}).get("data", {})
        self.n_points = int(data.get("points_shape", [1024, 3])[0])
        self.image_shape = tuple(int(v) for v in data.get("image_shape", [100, 160]))
        self.decisions = 0
        self.hovers = 0
        self.skipped = 0
        self.out_of_line = 0  # odometry messages skipped for their stamp (older, or from the future)
        self.resyncs = 0  # times the node followed a new run of stamps (resync_after messages in line)
        self.run: list[tuple[M.Time, float]] = []  # the out-of-line run so far: (stamp, arrival clock)
        self.last_reason = ""
        self.new_odometry = False
        self.decided: M.Time | None = None  # the odometry stamp of the last decision
        self.frame = c.frame_id  # the odometry's frame: the plan's
        self.publish = lambda path, waypoint: None
        self.report = lambda text: None  # the status topic: "plan" or "hover: <reason>", once per decision
        self.cloud_reader = None
        self.cloud_pending: bytes | M.PointCloud2 | None = None  # the newest cloud not yet read (CDR or a message)
        self.reducing: tuple[int, float] | None = None  # (points, since) while a cloud is being reduced
        self.first_plan_ms: float | None = None
        self.stopped = threading.Event()

    # -- inputs ----------------------------------------------------------------------------------------
    def _skip(self, what: str, e: Exception) -> None:
        self.skipped += 1
        log.warning("skipped a %s message: %s", what, e)

    def on_points(self, msg: M.PointCloud2) -> None:
        try:
            pts = M.cloud_points(msg, FPS_MAX)
            if len(pts) == 0:
                raise ObservationError("the cloud has no finite point")
            if len(pts) != self.n_points:
                pts = pts[farthest_point_sample(pts, self.n_points, ordered=True)]
        except ObservationError as e:
            return self._skip("PointCloud2", e)
        self.points = Latest(pts.astype(np.float32), self.clock(), msg.header.stamp)

    def on_image(self, msg: M.Image) -> None:
        try:
            img = M.image_array(msg)
        except ObservationError as e:
            return self._skip("Image", e)
        try:  # one the planner refuses is refused here, before resizing: the node hovers, naming it
            check_image_size(img.shape, self.planner.policy.cfg)
        except ObservationError as e:
            self.image = Latest(img, self.clock(), msg.header.stamp, refused=str(e))
            return
        if img.shape != self.image_shape:
            from PIL import Image as PILImage

            h, w = self.image_shape
            img = np.asarray(PILImage.fromarray(img).resize((w, h), PILImage.Resampling.BOX), np.uint8)
        self.image = Latest(img, self.clock(), msg.header.stamp)

    def on_odometry(self, msg: M.Odometry) -> None:
        pose = M.odometry_pose(msg)
        norm = float(np.linalg.norm(pose[3:].astype(float)))
        if not (np.isfinite(pose).all() and abs(norm - 1.0) < 1e-3):
            bad = ObservationError(f"pose {pose.tolist()} is not finite with a unit quaternion")
            return self._skip("Odometry", bad)
        st = msg.header.stamp
        if self.c.trigger == "odometry" and st == self.decided:  # the same step sent again: nothing new
            return
        now = self.clock()
        why = self._out_of_line(self.odometry.stamp, self.odometry.received, st, now)
        if why:  # skipped, unless it completes a run of resync_after messages in line with each other
            follows = bool(self.run) and not self._out_of_line(*self.run[-1], st, now)
            self.run = [*self.run, (st, now)] if follows else [(st, now)]
            if len(self.run) < self.c.resync_after:
                self.out_of_line += 1
                return self._skip("Odometry", ObservationError(why))
            log.warning("the odometry's stamps jumped from %.3f s to %.3f s: following the new stamps after %d "
                        "consecutive messages in line with each other", M.seconds(self.odometry.stamp),
                        M.seconds(st), len(self.run))
            self.resyncs += 1
        self.run = []
        self.odometry = Latest(pose, now, st)
        self.frame = msg.header.frame_id or self.c.frame_id
        self.new_odometry = True

    def _out_of_line(self, stamp: M.Time | None, received: float, st: M.Time, now: float) -> str:
        """Why an odometry stamped ``st``, arriving at ``now``, does not follow one stamped ``stamp`` that
        arrived at ``received`` ('' when it does): it is older (out of order), or further ahead than
        ``future_tolerance`` beyond the node's clock time since then (a stamp from the future)."""
        if stamp is None:
            return ""
        s, s0 = M.seconds(st), M.seconds(stamp)
        if s < s0:
            return f"stamp {s:.3f} s is older than the latest {s0:.3f} s (out of order)"
        ahead = s - s0 - max(0.0, now - received)
        if ahead > self.c.future_tolerance:
            return (f"stamp {s:.3f} s is {ahead:.3f} s ahead of the latest {s0:.3f} s plus the time since it arrived "
                    f"(future_tolerance {self.c.future_tolerance:g} s): a glitch")
        return ""

    # -- decisions -------------------------------------------------------------------------------------
    def stale(self, now: float) -> str:
        """Why the inputs cannot be planned from now ('' when they can)."""
        limit = self.c.stale_periods * self.c.period
        for name, latest in (("odometry", self.odometry), ("scan", self.points), ("image", self.image)):
            if latest.value is None:
                return f"no {name} received yet"
            if now - latest.received > limit:
                why = f"{name} is {now - latest.received:.2f} s old (limit {limit:g} s)"
                reducing = self.reducing
                if name == "scan" and reducing is not None:
                    why += f", a cloud of {reducing[0]:,} points being reduced for {now - reducing[1]:.2f} s"
                return why
        return ""

    def decide(self) -> tuple[np.ndarray, str] | None:
        """One decision: (plan (H, 4), '') from fresh inputs, or (hover plan, why) at the current pose;
        None before any odometry (there is no pose to hold). Publishes through :attr:`publish`."""
        self.new_odometry = False
        self.decided = self.odometry.stamp
        if self.odometry.value is None:
            log.warning("no odometry received yet: nothing to publish")
            return None
        pose = self.odometry.value
        reason = self.stale(self.clock())
        if not reason and self.image.refused:
            reason = f"the observation was refused: {self.image.refused}"
        plan = None
        if not reason:
            obs = {"points": self.points.value, "image": self.image.value, "pose": pose}
            try:
                t0 = time.perf_counter()
                plan = np.asarray(self.planner.act(obs), np.float32)
                if self.first_plan_ms is None:
                    self.first_plan_ms = 1e3 * (time.perf_counter() - t0)
                    log.info("first decision planned in %.0f ms", self.first_plan_ms)
            except ObservationError as e:
                reason = f"the observation was refused: {e}"
            except PlanError as e:  # a non-finite plan (inference.on_invalid_plan=error): hold, keep running
                reason = f"the plan was invalid: {e}"
        if plan is None:
            self.hovers += 1
            wp = np.r_[pose[:3], quat_to_yaw(pose[3:7])].astype(np.float32)
            plan = np.tile(wp, (self.planner.policy.cfg.horizon, 1))
            if reason != self.last_reason:
                log.warning("hovering at the current pose: %s", reason)
        self.last_reason = reason
        self.decisions += 1
        header = M.Header(self.odometry.stamp or M.Time(), self.frame)  # the plan is in the odometry's frame
        self.publish(M.path_msg(plan, header), M.waypoint_pose(plan[0], header))
        self.report(f"hover: {reason}" if reason else "plan")
        return plan, reason

    def warm_up(self, steps: int = 2) -> float:
        """Plan ``steps`` times from a synthetic observation (a 3 m sphere of points, a grey image, a
        hover at 1.2 m) and reduce a synthetic cloud, then reset the planner to ``seed``: the first real
        decision runs on loaded kernels and warm caches, and plans as it would have without. Seconds taken."""
        t0 = time.perf_counter()
        d = np.random.default_rng(0).normal(size=(2 * self.n_points, 3))
        sphere = (3.0 * d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
        farthest_point_sample(sphere, self.n_points, ordered=True)
        obs = {"points": sphere[: self.n_points], "image": np.full(self.image_shape, 128, np.uint8),
               "pose": np.array([0, 0, 1.2, 1, 0, 0, 0], np.float32)}
        for _ in range(steps):
            try:
                self.planner.act(obs)
            except (ObservationError, PlanError) as e:  # the kernels ran all the same
                log.warning("the warm-up's plan was refused: %s", e)
        self.planner.reset(self.c.seed)
        seconds = time.perf_counter() - t0
        log.info("planner warmed up in %.1f s", seconds)
        return seconds

    def synchronised(self) -> bool:
        """Whether the latest scan and image carry the latest odometry's stamp."""
        return self.odometry.stamp is not None and self.points.stamp == self.odometry.stamp == self.image.stamp

    # -- transport -------------------------------------------------------------------------------------
    def attach(self, dp=None):
        """Readers and writers on the configured topics (sensor-data QoS in, reliable out)."""
        dp = dp if dp is not None else participant(self.c.dds)
        t = self.c.topics
        self.cloud_reader = reader(dp, t.points, M.PointCloud2, CLOUD_QOS)  # read by the ingest thread
        self.readers = [(reader(dp, t.image, M.Image, SENSOR_QOS), M.Image, self.on_image),
                        (reader(dp, t.odometry, M.Odometry, SENSOR_QOS), M.Odometry, self.on_odometry)]
        path_w, wp_w = writer(dp, t.plan, M.Path, COMMAND_QOS), writer(dp, t.waypoint, M.PoseStamped, COMMAND_QOS)
        status_w = writer(dp, t.status, M.String, COMMAND_QOS)

        def publish(path, waypoint):
            path_w.write(path)
            wp_w.write(waypoint)

        self.publish = publish
        self.report = lambda text: status_w.write(M.String(text))
        self.participant = dp
        return self

    def start_ingest(self, poll_s: float = 0.002) -> threading.Thread:
        """The thread that reads and reduces clouds (:meth:`on_points`), newest first and only: from
        :attr:`cloud_reader` (attached) or :attr:`cloud_pending` (set by hand), until :attr:`stopped`."""

        def ingest():
            while not self.stopped.is_set():
                raws = take_raw(self.cloud_reader) if self.cloud_reader is not None else []
                if raws:
                    self.cloud_pending = raws[-1]
                msg, self.cloud_pending = self.cloud_pending, None
                if msg is None:
                    time.sleep(poll_s)
                    continue
                try:
                    msg = M.cloud_from_cdr(msg) if isinstance(msg, bytes) else msg
                except Exception as e:  # noqa: BLE001 (any CDR that does not parse): skipped, like a bad cloud
                    self._skip("PointCloud2", e)
                    continue
                self.reducing = (int(msg.width) * int(msg.height), self.clock())
                try:
                    self.on_points(msg)
                finally:
                    self.reducing = None

        thread = threading.Thread(target=ingest, name="caveat-cloud-ingest", daemon=True)
        thread.start()
        return thread

    def poll(self) -> None:
        """Hand every waiting image and odometry to its handler, the odometry last (a decision on a new
        odometry then sees the image sent with it; clouds have their own thread)."""
        for r, msg_type, handle in self.readers:
            for msg in take(r, msg_type):
                handle(msg)

    def spin(self, poll_s: float = 0.002) -> None:
        """Decide until ``max_decisions`` (or :attr:`stopped` is set): every ``period`` s, or on each new
        odometry; clouds meanwhile on the ingest thread."""
        self.stopped.clear()
        self.start_ingest()
        try:
            self._loop(poll_s)
        finally:
            self.stopped.set()

    def _loop(self, poll_s: float) -> None:
        next_tick = self.clock()
        while not self.stopped.is_set() and (not self.c.max_decisions or self.decisions < self.c.max_decisions):
            self.poll()
            now = self.clock()
            if self.c.trigger == "odometry":
                # lock-step: decide once the scan and image of the new odometry's stamp are in (or a
                # period has passed without them: then the staleness check decides)
                if self.new_odometry and self.synchronised():
                    self.decide()
                elif self.new_odometry and now - self.odometry.received > self.c.period:
                    log.warning("no scan and image of the odometry's stamp %.3f s within a period: deciding on the "
                                "latest ones", M.seconds(self.odometry.stamp))
                    self.decide()
            elif now >= next_tick:
                self.decide()
                next_tick += self.c.period * max(1, int((now - next_tick) // self.c.period) + 1)
            time.sleep(poll_s)
