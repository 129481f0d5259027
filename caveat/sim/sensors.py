"""Onboard sensors: the OS-2 360-degree LiDAR, the forward LiDAR and the forward mono camera.

Frames: the *sensor frame* of a LiDAR is the UAV body frame (x forward, y left, z up; the UAV flies
level, so only yaw matters) translated to the sensor's mount point. Beams are cast by
:class:`caveat.geometry.raycast.RayCaster` against the scene's exact geometry, which holds no UAV
part, so the cage never appears in a scan (the tests check the ranges against ``mj_multiRay`` and
against trimesh on the exported mesh). Beams are stored column by column (all elevations of one
azimuth together), which lets the caster share work within a column.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import mujoco
import numpy as np

from caveat.geometry.fps import farthest_point_sample
from caveat.geometry.raycast import RayCaster
from caveat.geometry.transforms import rot_z
from caveat.sim.configuration import CameraConfig, ForwardLidarConfig, Os2Config


@dataclass
class LidarScan:
    """One OS-2 frame. ``ranges`` (K,) m, ``inf`` for a miss; ``points`` (K, 3) in the sensor
    frame, NaN for a miss; ``hit`` (K,) bool. Beams are ordered column by column."""

    ranges: np.ndarray
    points: np.ndarray
    hit: np.ndarray


class Os2Lidar:
    """Ouster OS-2 32-beam LiDAR: ``channels`` beams evenly spread over +-vfov/2, ``columns``
    azimuths over 360 degrees (column 0 looks along body +x, counter-clockwise)."""

    def __init__(self, cfg: Os2Config) -> None:
        self.cfg = cfg
        el = np.radians(np.linspace(cfg.vfov_deg / 2, -cfg.vfov_deg / 2, cfg.channels))
        az = 2 * np.pi * np.arange(cfg.columns) / cfg.columns
        A, E = np.meshgrid(az, el, indexing="ij")  # column-major: all channels of column 0 first
        self.dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
        self.groups = np.arange(0, len(self.dirs) + 1, cfg.channels)

    def origin(self, pos: np.ndarray, yaw: float) -> np.ndarray:
        return np.asarray(pos) + rot_z(yaw) @ np.asarray(self.cfg.mount, dtype=float)

    def scan(self, caster: RayCaster, pos: np.ndarray, yaw: float,
             rng: np.random.Generator | None = None) -> LidarScan:
        cfg = self.cfg
        dirs_w = self.dirs @ rot_z(yaw).T
        r = caster.cast(self.origin(pos, yaw), dirs_w, cfg.max_range, self.groups)
        if rng is not None and cfg.noise_std > 0:
            r = r + rng.normal(0.0, cfg.noise_std, size=r.shape)
        if rng is not None and cfg.dropout > 0:
            r[rng.random(r.shape) < cfg.dropout] = np.inf
        r[r < cfg.min_range] = np.inf
        hit = np.isfinite(r)
        pts = self.dirs * np.where(hit, r, np.nan)[:, None]
        return LidarScan(r, pts, hit)

    def sample(self, scan: LidarScan, n: int | None = None) -> np.ndarray:
        """``n`` (default ``num_points``) farthest-point samples of the returns, float32 (n, 3).

        Fewer returns than ``n`` repeat earlier samples; a scan with no return at all gives zeros
        (the sensor saw nothing within range).
        """
        n = self.cfg.num_points if n is None else n
        pts = scan.points[scan.hit]
        if len(pts) == 0:
            return np.zeros((n, 3), np.float32)
        return pts[farthest_point_sample(pts, n, ordered=True)].astype(np.float32)


@dataclass(eq=False)
class ForwardScan:
    """One forward-LiDAR frame in the world frame: ``origin`` (3,), unit ``dirs`` (K, 3),
    ``ranges`` (K,) m with ``inf`` for no return within ``max_range``, and the sensor ``yaw``.
    Beams are column-major: ``ranges.reshape(columns, rows)``, columns left to right, rows top to
    bottom."""

    origin: np.ndarray
    dirs: np.ndarray
    ranges: np.ndarray
    max_range: float
    yaw: float

    @property
    def hit(self) -> np.ndarray:
        return np.isfinite(self.ranges)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ForwardScan):
            return NotImplemented
        return (self.max_range == other.max_range and self.yaw == other.yaw
                and all(np.array_equal(getattr(self, k), getattr(other, k)) for k in ("origin", "dirs", "ranges")))

    @property
    def endpoints(self) -> np.ndarray:
        """Ray ends (K, 3): the return, or the point at ``max_range`` for a beam with none."""
        return self.origin + self.dirs * np.where(self.hit, self.ranges, self.max_range)[:, None]


class ForwardLidar:
    """Forward-looking LiDAR: ``rows x columns`` beams evenly spread over ``hfov x vfov``."""

    def __init__(self, cfg: ForwardLidarConfig) -> None:
        self.cfg = cfg
        az = np.radians(np.linspace(cfg.hfov_deg / 2, -cfg.hfov_deg / 2, cfg.columns))  # left to right
        el = np.radians(np.linspace(cfg.vfov_deg / 2, -cfg.vfov_deg / 2, cfg.rows))  # top to bottom
        A, E = np.meshgrid(az, el, indexing="ij")  # column-major, like the OS-2
        self.dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
        self.groups = np.arange(0, len(self.dirs) + 1, cfg.rows)

    def scan(self, caster: RayCaster, pos: np.ndarray, yaw: float) -> ForwardScan:
        rz = rot_z(yaw)
        origin = np.asarray(pos) + rz @ np.asarray(self.cfg.mount, dtype=float)
        dirs_w = self.dirs @ rz.T
        r = caster.cast(origin, dirs_w, self.cfg.max_range, self.groups)
        return ForwardScan(origin, dirs_w, r, self.cfg.max_range, float(yaw))


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """ITU-R 601 luma of an (H, W, 3) uint8 image."""
    return (rgb @ np.array([0.299, 0.587, 0.114], dtype=np.float32)).astype(np.uint8)


def resize_gray(img: np.ndarray, height: int, width: int) -> np.ndarray:
    """Area-average resize; exact block means when the sizes divide, PIL's box filter otherwise."""
    h, w = img.shape
    if (h, w) == (height, width):
        return img
    if h % height == 0 and w % width == 0:
        # the block means of img.reshape(height, fh, width, fw).mean(axis=(1, 3), dtype=float32), rounded
        # half to even: integer sums (exact; rows first, over contiguous memory) divided in float32
        # as numpy's mean divides, 3x faster at 640 x 400 -> 160 x 100 (docs/benchmarks.md, "Collection")
        fh, fw = h // height, w // width
        sums = img.reshape(height, fh, w).sum(axis=1, dtype=np.uint32).reshape(height, width, fw).sum(axis=2)
        return np.round(sums.astype(np.float32) / np.float32(fh * fw)).astype(np.uint8)
    from PIL import Image

    return np.asarray(Image.fromarray(img).resize((width, height), Image.Resampling.BOX))


def _headless_gl_fallback() -> None:
    """MuJoCo imported before caveat on a machine with no display picks GLFW, which cannot work
    there; switch its renderer to EGL (what ``MUJOCO_GL=egl`` would have chosen)."""
    if os.environ.get("DISPLAY"):
        return
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "_MUJOCO_GL", None) == "":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        from mujoco.egl import GLContext

        gl_context.GLContext = GLContext


_GL_CONTEXTS: dict[int, object] = {}  # process id -> this process's OpenGL context


def _gl_context():
    """The process's one OpenGL context, created on first use and current on return. Every camera of
    the process renders into its own MuJoCo offscreen framebuffer within it: creating a context costs
    about 0.3 s on software GL (a new scene, so each collection episode, paid it), one per process
    is paid once. Keyed by process id: a forked child never uses its parent's context."""
    from mujoco.rendering.classic import gl_context

    ctx = _GL_CONTEXTS.get(os.getpid())
    if ctx is None:
        ctx = _GL_CONTEXTS[os.getpid()] = gl_context.GLContext(64, 64)  # rendering goes to MuJoCo's framebuffer
    ctx.make_current()
    return ctx


class Camera:
    """Forward mono camera: renders the UAV's camera offscreen at the native size (640 x 400),
    converts to gray and resizes to ``width x height``. Needs a GL context: ``MUJOCO_GL=egl``
    renders headless (set by :mod:`caveat.sim` if unset). Shadows and MSAA are off: on software GL
    they cost about 10x. The pixels are those of ``mujoco.Renderer`` (tested); the GL context is
    the process's one (:func:`_gl_context`), each camera has its own MuJoCo render context."""

    def __init__(self, model, cfg: CameraConfig, camera_id: int, hidden_groups: tuple[int, ...] = (3,)) -> None:
        self.cfg = cfg
        self.camera_id = camera_id
        self.model = model
        self.context = None
        _headless_gl_fallback()
        if cfg.native_width > model.vis.global_.offwidth or cfg.native_height > model.vis.global_.offheight:
            raise ValueError(f"camera {cfg.native_width} x {cfg.native_height} exceeds the model's offscreen "
                             f"framebuffer ({model.vis.global_.offwidth} x {model.vis.global_.offheight})")
        try:
            _gl_context()
            self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        except mujoco.FatalError as e:
            raise RuntimeError(
                f"cannot create an OpenGL context for the camera ({e}). Without a display, set "
                "MUJOCO_GL=egl before MuJoCo is imported (importing caveat first does it), or disable "
                "the camera with sensors.camera.enabled=false") from e
        self.scene = mujoco.MjvScene(model=model, maxgeom=10000)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        self.option = mujoco.MjvOption()
        for g in hidden_groups:
            self.option.geomgroup[g] = 0
        self.view = mujoco.MjvCamera()
        self.view.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.view.fixedcamid = camera_id
        self.rect = mujoco.MjrRect(0, 0, cfg.native_width, cfg.native_height)
        self._rgb = np.empty((cfg.native_height, cfg.native_width, 3), np.uint8)

    def _draw(self, data) -> np.ndarray:
        """Render into this camera's framebuffer; its RGB pixels, rows bottom to top (OpenGL's order)."""
        if self.context is None:
            raise RuntimeError("the camera is closed")
        mujoco.mjv_updateScene(self.model, data, self.option, None, self.view, mujoco.mjtCatBit.mjCAT_ALL.value,
                               self.scene)
        _gl_context()
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.context)  # this camera's buffer
        mujoco.mjr_render(self.rect, self.scene, self.context)
        mujoco.mjr_readPixels(self._rgb, None, self.rect, self.context)
        return self._rgb

    def rgb(self, data) -> np.ndarray:
        """The camera's (native_height, native_width, 3) uint8 colour image (a new array)."""
        return self._draw(data)[::-1].copy()

    def render(self, data) -> np.ndarray:
        """The recorded (height, width) gray image."""
        gray = to_gray(self._draw(data))[::-1]
        return resize_gray(np.ascontiguousarray(gray), self.cfg.height, self.cfg.width)

    def close(self) -> None:
        if self.context is not None:
            _gl_context()
            self.context.free()
            self.context = None
