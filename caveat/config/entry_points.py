"""The entry points' schemas: what one command line composes (``python -m caveat.eval``, ``caveat.train``,
``caveat.expert.collect``, ``caveat.demo``, ``caveat.dagger``, ``caveat.deploy.ros2|sim_bridge``, the scene tools),
from the schemas each package keeps beside its code (``caveat/<package>/configuration.py``). Registered
with Hydra's ConfigStore by :func:`caveat.config.register_configs`.

Validation and derived values live in ``__post_init__`` (called by :func:`caveat.config.to_object`),
never in YAML. Units: metres, seconds, degrees where the name says ``_deg``, radians otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from caveat.common.parallel import RUNNERS
from caveat.common.tasks import dotted, task
from caveat.deploy.configuration import DdsConfig, Ros2TopicsConfig
from caveat.errors import require
from caveat.eval.configuration import AblationConfig
from caveat.expert.configuration import DatasetConfig, ExpertConfig, LearnerConfig
from caveat.inference.configuration import PlannerConfig
from caveat.models.configuration import ModelConfig
from caveat.sim.configuration import CoverageConfig, EnvConfig, FlightConfig, SensorsConfig, ServoingConfig
from caveat.train.configuration import AUG_OPS, TrainConfig


@dataclass
class SimConfig:
    """Everything an environment needs."""

    env: EnvConfig = field(default_factory=EnvConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    flight: FlightConfig = field(default_factory=FlightConfig)
    coverage: CoverageConfig = field(default_factory=CoverageConfig)
    task: str = "exploration"  # exploration | servoing (``task=servoing`` also picks its scenes and expert)
    servoing: ServoingConfig = field(default_factory=ServoingConfig)

    def __post_init__(self) -> None:
        task(self.task)  # a known task (caveat.common.tasks.TASKS)


@dataclass
class SceneToolConfig(SimConfig):
    """``python -m caveat.sim.render|export|watch`` and the demo."""

    seed: int = 0  # scene seed (and episode seed)
    out: str | None = None  # output file (PNG for render, STL/OBJ/PLY for export, folder for watch)
    steps: int = 60  # decision steps for watch/demo
    viewer: str = "auto"  # watch: auto (viewer if a display exists), viewer, frames


@dataclass
class TrainRunConfig:
    """``python -m caveat.train``."""

    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    task: str = "exploration"  # exploration | servoing: picks the default data and runs folders
    data: list[str] | None = None  # demo files or folders of them (default: the task's demo folder)
    runs_dir: str | None = None  # run directories are created here (default: the task's runs folder)
    run_dir: str | None = None  # an explicit run directory (default: runs_dir/<time>_<model>_<train>)
    resume: bool = False  # continue the run in run_dir, or the latest one in runs_dir
    # fine-tune: a new run starts from these weights (a run's or checkpoint's EMA weights, or a policy
    # folder's) and keeps their action normaliser, so the network's outputs keep their meaning (DAgger)
    init_from: str | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        spec = task(self.task)
        if self.data is None:
            self.data = [spec.demo_dir]
        if self.runs_dir is None:
            self.runs_dir = spec.runs_dir
        require(not self.train.trail_dropout or self.model.trail > 0,
               f"train.trail_dropout={self.train.trail_dropout} needs a policy with a trail (model.trail > 0)")


@dataclass
class EvalConfig(SimConfig):
    """``python -m caveat.eval``: trials of one or more planners, coverage against distance."""

    planner: str = "caveat"  # caveat | expert | nearest_frontier | random_walk (servoing: caveat | expert)
    # protocol v2 (docs/evaluation.md): layouts x starts trials, the same for every variant. Trial i flies
    # layout i // starts from start i % starts: its seed episode_seed(seed, i) draws the start (and resets the
    # planner); its layout is scene seed first_layout + i // starts (layout_seeds=index), or drawn from the
    # trial's own seed (layout_seeds=trial: a new layout per trial, task=servoing). env.scene_seed fixes one
    # layout (layouts=1); a mesh is one layout.
    layouts: int = 5
    starts: int = 4
    first_layout: int = 0
    layout_seeds: str = "index"  # index | trial
    # the sealed test split (caveat/eval/splits.py: layouts 100-109 of the test families) flies only with
    # final=true, for a policy about to ship; its summary records it
    final: bool = False
    trials: int | None = None  # protocol v1's key: trials=N means layouts=1 starts=N
    seed: int = 0
    checkpoint: str | None = None  # default: the last checkpoint of the latest run in runs_dir
    checkpoints: dict[str, str] = field(default_factory=dict)  # named checkpoints (run dirs or files) ...
    policy: str = ""  # ... of which a variant may pick one by name (empty: checkpoint)
    degrade: dict[str, float] = field(default_factory=dict)  # test-time camera degradation: op -> strength
    runs_dir: str | None = None  # default: the task's runs folder
    out_dir: str | None = None  # default: runs_dir/eval/<time>_<env>_<ablation or planner>
    inference: PlannerConfig = field(default_factory=PlannerConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    ablation: AblationConfig = field(default_factory=AblationConfig)
    max_steps: int = 400  # a trial ends at this many decision steps ...
    max_distance: float = 200.0  # ... or this distance (m) (budget=fixed; budget=scene scales both with the
    # free floor area of the scene's coverage reference, budget=auto takes the family's rule: caveat/eval/budget.py)
    budget: str = "auto"  # auto | fixed | scene
    # ... or when it stalled: over the last stall_distance m flown, or over the last stall_steps steps, coverage
    # grew by less than stall_gain points and the UAV ended less than stall_move m from where that stretch
    # began (so a planner still gaining coverage, or still travelling somewhere, is never stopped); a scene
    # budget scales the window with its caps (caveat/eval/budget.py) ...
    stall_distance: float = 30.0
    stall_steps: int = 100
    stall_gain: float = 0.5
    stall_move: float = 2.0
    full_coverage: float = 99.9  # ... or when the coverage reference is observed to this % (complete) ...
    # ... or when the parallel frontier map has no frontier with a viewpoint left, after this many steps (a UAV
    # that faces a wall at the start sees too little free space for any frontier cluster: not "explored")
    min_steps: int = 30
    grid_step: float = 1.0  # m, the common distance grid of the curves
    auc_cap: float | None = None  # m, AUC up to here (default max_distance)
    runner: str = "local"  # local (process pool) | ray
    workers: int = 2
    trial_plots: int = 3  # top-down pictures of the first trials of each variant
    progress: bool = True
    # record=bag: every trial as a ROS 2 bag (MCAP) in <record_dir or out_dir/bags>/<variant>/trial_<i>/:
    # the observations, plans and waypoints on the ROS 2 node's topics (docs/deployment.md, "Bags"; [deploy]).
    # record=rerun: every trial as a Rerun recording, <record_dir or out_dir/rerun>/<variant>/trial_<i>.rrd
    # (caveat/viz/recording.py; [viz])
    record: str = "none"  # none | bag | rerun
    record_dir: str | None = None

    @property
    def n_trials(self) -> int:
        return self.layouts * self.starts

    def layout_of(self, index: int) -> int | None:
        """The scene seed trial ``index`` flies (None: drawn from the trial's seed)."""
        if self.layout_seeds == "trial":
            return None
        if self.env.scene_seed is not None:
            return int(self.env.scene_seed)
        return self.first_layout + index // self.starts

    def __post_init__(self) -> None:
        if self.trials is not None:  # protocol v1: N starts on one layout
            require(self.trials > 0, f"trials must be positive, got {self.trials} (protocol v2: layouts= x starts=)")
            self.layouts, self.starts = 1, self.trials
        for name in ("layouts", "starts", "max_steps", "max_distance"):
            require(getattr(self, name) > 0, f"{name} must be positive, got {getattr(self, name)}")
        require(self.layout_seeds in ("index", "trial"),
               f"layout_seeds must be index or trial, got {self.layout_seeds!r}")
        require(self.record in ("none", "bag", "rerun"), f"record must be none, bag or rerun, got {self.record!r}")
        require(self.budget in ("auto", "fixed", "scene"), f"budget must be auto, fixed or scene, got {self.budget!r}")
        if self.env.family == "mesh":
            self.layouts = 1  # one mesh, one layout: its starts vary
        require(self.env.scene_seed is None or self.layouts == 1,
               f"env.scene_seed={self.env.scene_seed} fixes one layout, but layouts={self.layouts}: leave "
               "env.scene_seed unset (layout j is scene seed first_layout + j) or set layouts=1")
        require(self.runner in RUNNERS, f"runner must be one of {RUNNERS}, got {self.runner!r}")
        require(self.workers >= 1, f"workers must be >= 1, got {self.workers}")
        super().__post_init__()
        spec = task(self.task)
        require(spec.planners is None or self.planner in spec.planners,
               f"task={self.task} evaluates planner {' or '.join(spec.planners or ())}, not {self.planner}")
        if spec.max_steps:
            self.max_steps = min(self.max_steps, dotted(self, spec.max_steps))
        require(not self.policy or self.policy in self.checkpoints,
               f"policy={self.policy!r} names none of checkpoints {sorted(self.checkpoints)}")
        unknown = sorted(set(self.degrade) - set(AUG_OPS))
        require(not unknown, f"degrade: unknown operations {unknown}; known: {list(AUG_OPS)}")
        require(all(v >= 0 for v in self.degrade.values()), "degrade strengths must be >= 0")
        if self.runs_dir is None:
            self.runs_dir = spec.runs_dir
        if self.env.max_steps < self.max_steps:
            self.env.max_steps = self.max_steps


@dataclass
class CollectConfig(SimConfig):
    """``python -m caveat.expert.collect``: demonstrations of an expert, as HDF5."""

    expert: ExpertConfig = field(default_factory=ExpertConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)  # DAgger: a policy flies, the expert labels
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    episodes: int = 8  # per family
    seed: int = 0  # run seed: episode i uses a seed derived from (seed, i)
    workers: int = 1  # 1: in this process; K > 1: K worker processes
    runner: str = "local"  # local (process pool) | ray
    out: str | None = None  # file for one family (default data/demos/<family>.h5), folder for a dataset
    on_error: str = "retry"  # a failing episode: retry (then raise), skip, raise
    retries: int = 2
    points_dtype: str = "float32"  # float32 | float16
    progress: bool = True

    def __post_init__(self) -> None:
        require(self.episodes > 0, f"episodes must be positive, got {self.episodes}")
        require(self.workers >= 1, f"workers must be >= 1, got {self.workers}")
        require(self.runner in RUNNERS, f"runner must be one of {RUNNERS}, got {self.runner!r}")
        require(self.on_error in ("retry", "skip", "raise"),
               f"on_error must be retry, skip or raise, got {self.on_error!r}")
        require(self.retries >= 0, "retries must be >= 0")
        require(self.points_dtype in ("float32", "float16"), "points_dtype must be float32 or float16")
        super().__post_init__()
        spec = task(self.task)
        require(spec.expert is None or self.expert.kind == spec.expert,
               f"task={self.task} collects with expert={spec.expert}, not {self.expert.kind}")
        if spec.max_steps:
            self.env.max_steps = min(self.env.max_steps, dotted(self, spec.max_steps))
        if self.expert.max_steps > self.env.max_steps:
            self.expert.max_steps = self.env.max_steps  # the episode ends first anyway


@dataclass
class DemoConfig(CollectConfig):
    """``python -m caveat.demo``: the main job on small defaults."""

    out_dir: str = "demo_out"  # pictures, tables, demos, the training run and the evaluations go here
    workers: int = 2  # collection and evaluation processes
    stages: list[str] = field(default_factory=lambda: ["explore", "pretrained", "collect", "train", "eval"])
    pretrained: str = "caveat-small"  # the shipped policy the pretrained stage evaluates (or a run / folder)
    train_preset: str = "demo"  # train=... of python -m caveat.train (model=small)
    eval_env: str = "complex_topology_test"  # env=... of python -m caveat.eval (both evaluation stages)
    eval_ablation: str = "baselines"  # ablation=...: CAVEAT, the expert and a random walk
    layouts: int = 2  # evaluation protocol v2 (docs/evaluation.md): layouts x starts paired trials
    starts: int = 2
    train_args: list[str] = field(default_factory=list)  # more overrides, e.g. '["train.max_steps=100"]'
    eval_args: list[str] = field(default_factory=list)  # more overrides of both evaluations, e.g. '["max_steps=200"]'
    trials: int | None = None  # protocol v1's trial count: refused, with the keys that replaced it

    def __post_init__(self) -> None:
        super().__post_init__()
        known = {"explore", "pretrained", "collect", "train", "eval"}
        require(set(self.stages) <= known, f"demo stages must be among {sorted(known)}, got {self.stages}")
        require(self.trials is None, "demo trials= is protocol v1; the demo evaluates layouts x starts paired "
                                    f"trials now: use layouts=N starts=M (defaults {self.layouts} x {self.starts})")
        require(self.layouts > 0 and self.starts > 0, "demo layouts and starts must be positive")


@dataclass
class DaggerConfig(CollectConfig):
    """``python -m caveat.dagger``: DAgger rounds with the map-based expert as labeller (docs/policy.md)."""

    policy: str = "caveat-small"  # round 0's learner: a shipped policy, policy folder, run or checkpoint
    rounds: int = 2
    betas: list[float] = field(default_factory=lambda: [0.5, 0.25])  # per round (the last repeats)
    base_data: list[str] = field(default_factory=lambda: ["data/demos/small"])  # aggregated with every round
    out: str | None = "data/dagger"  # round r's demo files: <out>/round_<r>/<family>.h5
    runs_dir: str = "runs/dagger"  # round r's run: <runs_dir>/round_<r>
    train_preset: str = "cpu"  # train=... of the fine-tuning
    train_args: list[str] = field(default_factory=list)  # more overrides, e.g. '["train.max_steps=500"]'

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.rounds >= 1, f"dagger rounds must be >= 1, got {self.rounds}")
        require(len(self.betas) >= 1 and all(0 <= b <= 1 for b in self.betas),
               f"dagger betas must be probabilities in [0, 1], got {self.betas}")
        require(bool(self.dataset.families), "dagger needs dataset=<name>: the families and episodes of a round")


@dataclass
class Ros2NodeConfig:
    """``python -m caveat.deploy.ros2``: the receding-horizon planner as a ROS 2 node over DDS.

    Args:
        period: s between decisions (``trigger=timer``); the policy was trained at 1 Hz.
        trigger: ``timer`` (every ``period``) or ``odometry`` (one decision per new odometry message:
            lock-step with a simulator bridge).
        stale_periods: an input older than this many periods (or never received) is stale: the node
            publishes a hover at the current pose instead of a plan, and logs why.
        max_decisions: stop after this many decisions (0: run until interrupted).
        mount: the OS-2's position on the body (m), for the SDF guidance.
        future_tolerance: s an odometry stamp may run ahead of the previous accepted one plus the node's
            clock time since it arrived; a message further ahead (or older than the previous one) is out
            of line: skipped and counted (a glitch stamped in the future cannot lock the node out).
        resync_after: this many consecutive out-of-line odometry messages whose stamps are in line with
            each other (a restarted simulator, a clock that jumped) become the new timeline.
    """

    policy: str = "caveat-small"
    dds: DdsConfig = field(default_factory=DdsConfig)
    topics: Ros2TopicsConfig = field(default_factory=Ros2TopicsConfig)
    frame_id: str = "odom"  # the outputs' frame when the odometry names none (else the odometry's own)
    period: float = 1.0
    trigger: str = "timer"  # timer | odometry
    stale_periods: float = 2.0
    max_decisions: int = 0
    mount: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.12])
    seed: int = 0
    inference: PlannerConfig = field(default_factory=PlannerConfig)
    future_tolerance: float = 10.0
    resync_after: int = 3

    def __post_init__(self) -> None:
        require(self.period > 0 and self.stale_periods > 0, "ros2 period and stale_periods must be positive")
        require(self.future_tolerance >= 0, f"ros2 future_tolerance must be >= 0 s, got {self.future_tolerance}")
        require(self.resync_after >= 1, f"ros2 resync_after must be >= 1, got {self.resync_after}")
        require(self.trigger in ("timer", "odometry"), f"ros2 trigger must be timer or odometry, got {self.trigger!r}")
        require(self.max_decisions >= 0, "ros2 max_decisions must be >= 0")


@dataclass
class SimBridgeConfig(SimConfig):
    """``python -m caveat.deploy.sim_bridge``: the simulator on the node's topics. Per step it publishes
    the scan, image and odometry (stamped with the simulation time), waits up to ``command_timeout``
    s for the node's waypoint of that stamp, and flies it (a hover when none came)."""

    dds: DdsConfig = field(default_factory=DdsConfig)
    topics: Ros2TopicsConfig = field(default_factory=Ros2TopicsConfig)
    frame_id: str = "odom"
    seed: int = 0
    steps: int = 0  # 0: env.max_steps
    command_timeout: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.command_timeout > 0 and self.steps >= 0, "sim_bridge needs command_timeout > 0, steps >= 0")
