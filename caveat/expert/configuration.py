"""The expert's and the collection's schemas (docs/expert.md): the map explorers' settings, the dataset
presets of a collection, and the learner that flies a DAgger round's episodes.

Validation and derived values live in ``__post_init__`` (called by :func:`caveat.config.to_object`),
never in YAML. Units: metres, seconds, degrees where the name says ``_deg``, radians otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from caveat.errors import require
from caveat.inference.configuration import PlannerConfig


@dataclass
class ExpertConfig:
    """FUEL-style frontier explorer (``caveat.expert``); FUEL's values in ``docs/expert.md``.

    The path and yaw-cost limits come from the flight config (``flight.v_max``,
    ``flight.yaw_rate_max``), so the planner and the flight layer cannot disagree.
    ``window`` > 0 makes the map explorers forget all but their last ``window`` observations (the
    information bound, docs/expert.md "A windowed expert"); 0, the default, is the whole-episode expert.
    """

    kind: str = "fuel"  # fuel | nearest_frontier | servoing (the tag-approach expert of task=servoing)
    voxel: float = 0.1  # map resolution (m)
    p_hit: float = 0.65
    p_miss: float = 0.35
    p_min: float = 0.12
    p_max: float = 0.9
    p_occ: float = 0.8  # occupied above this probability
    p_first: float = 0.8  # a voxel's first observation starts here
    tsdf_trunc: float = 0.2  # TSDF truncation (m)
    inflate: float = 0.2  # planning keeps every point of its free voxels this far from occupied voxels (m)
    unknown_margin: float = 0.2  # and from unknown ones (m): the cage radius, so it never enters unknown space
    box_z: list[float] = field(default_factory=lambda: [0.5, 2.0])  # frontier box above the floor (m)
    plan_z: list[float] = field(default_factory=lambda: [0.6, 1.8])  # flight band of the planner (m)
    cluster_min: int = 40  # frontier cells of the smallest cluster planned for
    cluster_size_xy: float = 1.5  # clusters wider than this (m from their mean) are split by PCA
    down_sample: int = 3  # frontier cells are downsampled to voxel * down_sample for viewpoints
    vp_radii: list[float] = field(default_factory=lambda: [0.8, 1.2, 1.6, 2.0, 2.4])  # ring radii (m)
    vp_bearings: int = 24
    vp_min_coverage: int = 4  # downsampled cells a viewpoint must see
    vp_top: int = 15  # viewpoints kept per cluster
    # when no target is left, the dormant clusters' viewpoints are computed again on the map as it is now (they
    # were computed when the cluster last changed); False: a dormant cluster stays dormant until its cells change
    # (the expert before 2026-12-24, docs/studies/expert-finishes.md)
    revive_dormant: bool = True
    vp_min_dist: float = 0.75  # FUEL's min_candidate_dist (m)
    vp_range: float = 4.5  # visibility range for viewpoint coverage (m, below the LiDAR's 5 m)
    w_dir: float = 1.5  # FUEL's motion-consistency weight
    refine_clusters: int = 7
    refine_dist: float = 5.0
    refine_ratio: float = 0.8
    reach_tol: float = 0.25  # a viewpoint counts as reached within this (m)
    exact_tsp: int = 11  # solve open ATSPs with up to this many clusters exactly (Held-Karp)
    # OR-Tools' local descent beyond exact_tsp stops at a local optimum or after tsp_solutions improving
    # solutions: bounds on work, so tours do not depend on the CPU's load; tsp_time_limit (s) is a safety
    # net far above them (it was 2 s until 2026-12-24, and building-scale tours ran into it)
    tsp_solutions: int = 200
    tsp_time_limit: float = 60.0
    max_steps: int = 400
    # no-progress bans (FUEL-style blacklisting, docs/studies/expert-finishes.md): when, over the last
    # progress_steps decisions, the map has gained fewer than progress_voxels known voxels and the UAV has ended
    # less than progress_move m from where it was (an oscillation, not a transit), the current target is banned
    # for ban_steps decisions, with every viewpoint within ban_radius m of it; 0: off (the expert before 2026-12-24)
    progress_steps: int = 20
    progress_voxels: int = 2000
    progress_move: float = 2.0
    ban_steps: int = 150
    ban_radius: float = 1.0
    # the information bound (docs/expert.md): the map remembers only the last ``window`` decision steps'
    # observations (rebuilt from them every step; the policy sees model.window = 33); 0: the whole episode
    window: int = 0
    # corrective demonstrations (DART-style noise injection, collection only, docs/policy.md): with
    # probability demo_noise_p per step the UAV executes the expert's waypoint moved by N(0, demo_noise_pos) m
    # in x and y and turned by N(0, demo_noise_yaw_deg), when the expert's own motion check passes it; the
    # recorded label stays the expert's waypoint, so the demos show recoveries from the states the
    # perturbations lead to (0: no noise, the plain behaviour-cloning data)
    demo_noise_p: float = 0.0
    demo_noise_pos: float = 0.35
    demo_noise_yaw_deg: float = 15.0

    def __post_init__(self) -> None:
        require(self.voxel > 0, f"expert.voxel must be positive, got {self.voxel}")
        require(self.inflate >= 0 and self.unknown_margin >= 0, "expert.inflate and expert.unknown_margin must be >= 0")
        for name in ("p_hit", "p_miss", "p_min", "p_max", "p_occ", "p_first"):
            require(0 < getattr(self, name) < 1, f"expert.{name} must be a probability in (0, 1)")
        require(self.p_min < self.p_occ < self.p_max, "expert needs p_min < p_occ < p_max")
        require(self.p_miss < 0.5 < self.p_hit, "expert needs p_miss < 0.5 < p_hit")
        require(len(self.box_z) == 2 and self.box_z[0] < self.box_z[1], "expert.box_z must be [low, high]")
        require(self.progress_steps >= 0 and self.progress_voxels >= 0 and self.progress_move >= 0,
               f"expert.progress_steps, progress_voxels and progress_move must be >= 0, got {self.progress_steps}, "
               f"{self.progress_voxels} and {self.progress_move}")
        require(self.tsp_solutions >= 0 and self.tsp_time_limit > 0,
               f"expert.tsp_solutions must be >= 0 and tsp_time_limit positive, got {self.tsp_solutions} and "
               f"{self.tsp_time_limit}")
        require(self.ban_steps > 0 and self.ban_radius > 0,
               f"expert.ban_steps and ban_radius must be positive, got {self.ban_steps} and {self.ban_radius}")
        require(not self.window or not (self.progress_steps or self.revive_dormant),
               "expert.window (the information bound) replays the expert without revival and bans exactly: set "
               "expert.revive_dormant=false expert.progress_steps=0 with it")
        require(len(self.plan_z) == 2 and self.plan_z[0] < self.plan_z[1], "expert.plan_z must be [low, high]")
        for name in ("cluster_min", "down_sample", "vp_bearings", "vp_top"):
            require(getattr(self, name) > 0, f"expert.{name} must be positive, got {getattr(self, name)}")
        require(all(r > 0 for r in self.vp_radii), f"expert.vp_radii must be positive, got {self.vp_radii}")
        require(1 <= self.exact_tsp <= 13, "expert.exact_tsp must be within 1..13 (Held-Karp is exponential)")
        require(self.window >= 0, f"expert.window must be >= 0 (0: the whole episode), got {self.window}")
        require(0 <= self.demo_noise_p <= 1, f"expert.demo_noise_p must be in [0, 1], got {self.demo_noise_p}")
        require(self.demo_noise_pos >= 0 and self.demo_noise_yaw_deg >= 0,
               "expert.demo_noise_pos and expert.demo_noise_yaw_deg must be >= 0")


@dataclass
class DatasetConfig:
    """A mix of families to collect in one go (``dataset=paper``); empty: the single ``env`` family."""

    name: str = ""
    families: dict[str, int] = field(default_factory=dict)  # family -> episodes

    def __post_init__(self) -> None:
        require(all(v > 0 for v in self.families.values()), "dataset.families needs positive episode counts")
        require(not self.families or bool(self.name), "a dataset with families needs a name")


@dataclass
class LearnerConfig:
    """DAgger (``caveat.dagger``, docs/policy.md): a learned policy flies the collection episodes and the
    expert, mapping alongside from the same observations, labels every visited state.

    Args:
        policy: the learner: a training run, checkpoint, policy folder or shipped policy's name; None:
            the expert flies (ordinary collection).
        beta: per step, the probability that the expert's own waypoint is executed instead of the
            learner's (the DAgger mixture; 0: the learner always flies).
        inference: the learner's receding-horizon planner (the evaluation's defaults).
        plan_labels: label every step with the expert's whole look-ahead of the policy's horizon (the
            ``plans`` field; training targets it) instead of only its next waypoint, whose successors
            would trace the learner's path (docs/policy.md, "DAgger").
    """

    policy: str | None = None
    beta: float = 0.5
    plan_labels: bool = True
    inference: PlannerConfig = field(default_factory=PlannerConfig)

    def __post_init__(self) -> None:
        require(0 <= self.beta <= 1, f"learner.beta must be in [0, 1], got {self.beta}")
