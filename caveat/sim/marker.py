"""Wall-mounted fiducial markers: the tag image, where a marker appears in the camera, and a detector.

The tag is drawn by the project, AprilTag-style: a square of ``CELLS x CELLS`` cells, a white quiet
zone one cell wide, a black border one cell wide and a 6 x 6 block of data bits (no rotational
symmetry, so a decoder can tell the tag's orientation). ``python -m caveat.sim.marker`` writes it to
``assets/markers/`` (the file is what one prints for a real-world test; the simulator draws the
same image from :func:`tag_image`).

Geometry. A :class:`Marker` sits on a wall with its centre ``center`` (m, world) and faces along
``yaw`` (its outward normal is ``(cos yaw, sin yaw, 0)``). The camera model matches
:class:`caveat.sim.sensors.Camera`: a pinhole at ``camera.mount`` in the body frame looking along
body +x, image x to the body's right, square pixels, continuous pixel coordinates with the image's
top-left corner at (0, 0).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from caveat.geometry.transforms import rot_z, wrap_angle
from caveat.sim.configuration import CameraConfig

CELLS = 10  # quiet zone + black border + 6 x 6 bits + black border + quiet zone
CELL_PX = 24  # pixels per cell of the texture image
ASSET = Path(__file__).resolve().parents[2] / "assets" / "markers"


def tag_bits(tag_id: int = 0) -> np.ndarray:
    """The 6 x 6 data bits (1: white) of tag ``tag_id``: seeded, 14-22 of them white, and chosen so that
    no rotation of the block matches itself in more than 24 of its 36 bits."""
    rng = np.random.default_rng([0xCA7E, int(tag_id)])
    while True:
        bits = rng.integers(0, 2, (6, 6))
        if 14 <= bits.sum() <= 22 and all((np.rot90(bits, k) == bits).sum() <= 24 for k in (1, 2, 3)):
            return bits.astype(np.uint8)


def tag_cells(tag_id: int = 0) -> np.ndarray:
    """The ``CELLS x CELLS`` cell pattern (1: white), row 0 at the top of the printed tag."""
    cells = np.ones((CELLS, CELLS), np.uint8)
    cells[1:-1, 1:-1] = 0
    cells[2:-2, 2:-2] = tag_bits(tag_id)
    return cells


def tag_image(tag_id: int = 0, cell_px: int = CELL_PX) -> np.ndarray:
    """The tag as an RGB uint8 image (``CELLS * cell_px`` square), black 20, white 235."""
    g = np.where(np.kron(tag_cells(tag_id), np.ones((cell_px, cell_px), np.uint8)) > 0, 235, 20).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2)


@dataclass
class Marker:
    """A square tag on a wall: ``center`` (m, world), outward normal at ``yaw`` (rad), edge ``size`` (m,
    the whole printed square including the quiet zone)."""

    center: tuple[float, float, float]
    yaw: float
    size: float = 0.8
    tag_id: int = 0

    @property
    def normal(self) -> np.ndarray:
        return np.array([math.cos(self.yaw), math.sin(self.yaw), 0.0])

    @property
    def right(self) -> np.ndarray:
        """The tag's +x (its right edge as a viewer facing it sees it)."""
        return np.array([-math.sin(self.yaw), math.cos(self.yaw), 0.0])

    @property
    def rot(self) -> np.ndarray:
        """Columns: right, up, normal (the frame of the MuJoCo plane that shows the tag)."""
        return np.stack([self.right, np.array([0.0, 0.0, 1.0]), self.normal], axis=1)

    def corners(self, inset_cells: float = 0.0) -> np.ndarray:
        """(4, 3) world corners top-left, top-right, bottom-right, bottom-left (as a viewer sees them),
        moved ``inset_cells`` cells inward (1: the outer corners of the black border)."""
        h = 0.5 * self.size * (1 - 2 * inset_cells / CELLS)
        c, r, u = np.asarray(self.center, float), self.right, np.array([0.0, 0.0, 1.0])
        return np.stack([c - h * r + h * u, c + h * r + h * u, c + h * r - h * u, c - h * r - h * u])

    def standoff_point(self, distance: float) -> np.ndarray:
        """The point ``distance`` m in front of the tag's centre, at its height."""
        return np.asarray(self.center, float) + distance * self.normal


def camera_pose(pos: np.ndarray, yaw: float, camera: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """World position of the camera and its body rotation for a UAV at ``pos`` with heading ``yaw``."""
    r = rot_z(yaw)
    return np.asarray(pos, float) + r @ np.asarray(camera.mount, float), r


def project(points: np.ndarray, pos: np.ndarray, yaw: float, camera: CameraConfig,
            width: int | None = None, height: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (..., 2) of world ``points`` (..., 3) in an image of ``width x height``
    (default: the policy's image) and their depth along the optical axis (...,) (m; <= 0: behind)."""
    w = camera.width if width is None else width
    h = camera.height if height is None else height
    origin, r = camera_pose(pos, yaw, camera)
    p = (np.asarray(points, float) - origin) @ r  # body axes: forward, left, up
    depth = p[..., 0]
    f = 0.5 * w / math.tan(math.radians(camera.hfov_deg) / 2)
    safe = np.where(depth > 1e-6, depth, 1e-6)
    uv = np.stack([0.5 * w - f * p[..., 1] / safe, 0.5 * h - f * p[..., 2] / safe], axis=-1)
    return uv, depth


@dataclass
class MarkerView:
    """Where the marker is relative to the UAV: ``distance`` (m, camera to centre), ``bearing`` (rad,
    horizontal angle of the centre off the optical axis, positive to the left), ``pixel`` (centre in the
    policy image), ``in_fov`` (the centre inside the image, in front), ``whole`` (all four corners
    too), ``visible`` (in the field of view, facing the camera, and the line of sight to its centre
    free), ``facing`` (rad, angle between the view ray and the normal)."""

    distance: float
    bearing: float
    pixel: tuple[float, float]
    in_fov: bool
    whole: bool
    visible: bool
    facing: float

    def as_dict(self) -> dict:
        return {"distance": self.distance, "bearing": self.bearing, "pixel": list(self.pixel),
                "in_fov": self.in_fov, "whole": self.whole, "visible": self.visible, "facing": self.facing}


def marker_view(marker: Marker, pos: np.ndarray, yaw: float, camera: CameraConfig, caster=None) -> MarkerView:
    """The marker as the camera at UAV pose ``(pos, yaw)`` sees it; ``caster`` (a
    :class:`~caveat.geometry.raycast.RayCaster`) adds the occlusion test."""
    origin, _ = camera_pose(pos, yaw, camera)
    c = np.asarray(marker.center, float)
    d = c - origin
    dist = float(np.linalg.norm(d))
    uv, depth = project(np.vstack([c, marker.corners()]), pos, yaw, camera)
    inside = (depth > 0.05) & np.all((uv >= 0) & (uv <= [camera.width, camera.height]), axis=-1)
    whole, centre = bool(inside.all()), bool(inside[0])
    bearing = float(wrap_angle(math.atan2(d[1], d[0]) - yaw))
    facing = float(math.acos(np.clip(-d @ marker.normal / max(dist, 1e-9), -1.0, 1.0)))
    visible = centre and facing < math.pi / 2
    if visible and caster is not None:
        hit = caster.cast(origin, (d / dist)[None], dist + 1.0)[0]
        visible = bool(hit >= dist - 0.05)  # the tag is 2 mm in front of its wall
    return MarkerView(dist, bearing, (float(uv[0, 0]), float(uv[0, 1])), centre, whole, visible, facing)


# ---------------------------------------------------------------------------------------------
# detection in a rendered image


@dataclass
class Detection:
    center: tuple[float, float]  # pixel (continuous coordinates)
    corners: np.ndarray  # (4, 2) outer corners of the black border: top-left, top-right, bottom-right, bottom-left
    score: float  # fraction of the 8 x 8 border-and-bit cells read correctly
    rotation: int  # quarter turns of the read pattern against the tag (0: upright)


def _homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    a = []
    for (x, y), (u, v) in zip(src, dst, strict=True):
        a.append([x, y, 1, 0, 0, 0, -u * x, -u * y, -u])
        a.append([0, 0, 0, x, y, 1, -v * x, -v * y, -v])
    _, _, vt = np.linalg.svd(np.asarray(a, float))
    return vt[-1].reshape(3, 3) / vt[-1, -1]


def read_cells(image: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """The 8 x 8 cells (border and bits) inside the quadrilateral ``corners`` (outer corners of the
    black border, clockwise from top-left), thresholded halfway between the darkest and brightest."""
    n = CELLS - 2
    hmat = _homography(np.array([[0, 0], [n, 0], [n, n], [0, n]], float), np.asarray(corners, float))
    t = np.arange(n) + 0.5
    gx, gy = np.meshgrid(t, t)
    q = np.stack([gx.ravel(), gy.ravel(), np.ones(n * n)])
    p = hmat @ q
    u, v = p[0] / p[2], p[1] / p[2]
    img = np.asarray(image, float)
    iu = np.clip(np.floor(u).astype(int), 0, img.shape[1] - 1)
    iv = np.clip(np.floor(v).astype(int), 0, img.shape[0] - 1)
    vals = img[iv, iu].reshape(n, n)
    return (vals > 0.5 * (vals.min() + vals.max())).astype(np.uint8)


def detect(image: np.ndarray, tag_id: int = 0, min_area: int = 12, min_score: float = 0.9) -> list[Detection]:
    """Find tag ``tag_id`` in a gray image (H, W) without knowing where it is: dark blobs are
    candidates, their extreme points along the diagonals give the border's corners (the camera has no
    roll, so the tag's edges stay near-vertical), and the 8 x 8 cells read through the homography must
    match the tag in some rotation. Returns detections sorted by score."""
    from scipy import ndimage

    img = np.asarray(image, float)
    local = ndimage.uniform_filter(img, size=max(9, min(img.shape) // 6))
    labels, n = ndimage.label(img < local - 8.0)
    want = tag_cells(tag_id)[1:-1, 1:-1]
    found = []
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        ys, xs = np.nonzero(labels[sl] == k)
        if len(xs) < min_area:
            continue
        xs, ys = xs + sl[1].start + 0.5, ys + sl[0].start + 0.5
        s, d = xs + ys, xs - ys
        corners = np.array([[xs[np.argmin(s)], ys[np.argmin(s)]], [xs[np.argmax(d)], ys[np.argmax(d)]],
                            [xs[np.argmax(s)], ys[np.argmax(s)]], [xs[np.argmin(d)], ys[np.argmin(d)]]])
        # the extreme pixels' centres lie half a pixel inside the border's outer corners
        centre = corners.mean(axis=0)
        corners = corners + 0.5 * np.sign(corners - centre)
        cells = read_cells(img, corners)
        scores = [float((np.rot90(cells, r) == want).mean()) for r in range(4)]
        r = int(np.argmax(scores))
        if scores[r] >= min_score:
            found.append(Detection((float(centre[0]), float(centre[1])), corners, scores[r], r))
    return sorted(found, key=lambda d: -d.score)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m caveat.sim.marker", description="write the fiducial tag as a PNG")
    ap.add_argument("--tag", type=int, default=0)
    ap.add_argument("--out", default=str(ASSET / "caveat_tag_0.png"))
    a = ap.parse_args(argv)
    from PIL import Image

    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(tag_image(a.tag)[..., 0]).save(out)
    print(f"wrote tag {a.tag} ({CELLS}x{CELLS} cells, {CELLS * CELL_PX} px) to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
