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
sampling, as the simulator samples an OS-2 scan. An image of another size than the policy's is
resized (area filter).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from caveat.config import Ros2NodeConfig
from caveat.deploy.ros2 import msgs as M
from caveat.deploy.ros2.dds import COMMAND_QOS, SENSOR_QOS, participant, reader, take, writer
from caveat.errors import ObservationError, PlanError
from caveat.geometry.fps import farthest_point_sample
from caveat.geometry.transforms import quat_to_yaw
from caveat.inference.receding_horizon import check_image_size

log = logging.getLogger("caveat.deploy.ros2")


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

    # -- inputs ----------------------------------------------------------------------------------------
    def _skip(self, what: str, e: Exception) -> None:
        self.skipped += 1
        log.warning("skipped a %s message: %s", what, e)

    def on_points(self, msg: M.PointCloud2) -> None:
        try:
            pts = M.cloud_points(msg)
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
                return f"{name} is {now - latest.received:.2f} s old (limit {limit:g} s)"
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
                plan = np.asarray(self.planner.act(obs), np.float32)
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
        return plan, reason

    def synchronised(self) -> bool:
        """Whether the latest scan and image carry the latest odometry's stamp."""
        return self.odometry.stamp is not None and self.points.stamp == self.odometry.stamp == self.image.stamp

    # -- transport -------------------------------------------------------------------------------------
    def attach(self, dp=None):
        """Readers and writers on the configured topics (sensor-data QoS in, reliable out)."""
        dp = dp if dp is not None else participant(self.c.dds)
        t = self.c.topics
        self.readers = [(reader(dp, t.points, M.PointCloud2, SENSOR_QOS), M.PointCloud2, self.on_points),
                        (reader(dp, t.image, M.Image, SENSOR_QOS), M.Image, self.on_image),
                        (reader(dp, t.odometry, M.Odometry, SENSOR_QOS), M.Odometry, self.on_odometry)]
        path_w, wp_w = writer(dp, t.plan, M.Path, COMMAND_QOS), writer(dp, t.waypoint, M.PoseStamped, COMMAND_QOS)

        def publish(path, waypoint):
            path_w.write(path)
            wp_w.write(waypoint)

        self.publish = publish
        self.participant = dp
        return self

    def poll(self) -> None:
        """Hand every waiting message to its handler, the odometry last (a decision on a new
        odometry then sees the scan and image sent with it)."""
        for r, msg_type, handle in self.readers:
            for msg in take(r, msg_type):
                handle(msg)

    def spin(self, poll_s: float = 0.002) -> None:
        """Decide until ``max_decisions`` (or forever): every ``period`` s, or on each new odometry."""
        next_tick = self.clock()
        while not self.c.max_decisions or self.decisions < self.c.max_decisions:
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
