"""Top-down pictures of scenes, trajectories and coverage (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

KIND_COLORS = {
    "wall": "#3a3a3a", "partition": "#5b6f8a", "column": "#7a5230", "crate": "#c08a3e",
    "pipe": "#2f7f7f", "duct": "#8a8a8a", "tray": "#9aa0a6", "mesh": "#555555",
}
_SKIP = ("floor", "ceiling")


def draw_scene(ax, scene, band: tuple[float, float] | None = None) -> None:
    """Footprints of the solids that reach into ``band`` (absolute z; default: all but floor/ceiling).
    In a building of several storeys, the floor of the band's storey is shaded, so that the openings
    to the storey below (an atrium, a stairwell) show."""
    from matplotlib.patches import Circle, Polygon

    def in_band(z0, z1):
        return band is None or (z1 > band[0] and z0 < band[1])

    if band is not None and len(scene.storeys) > 1:
        for b in scene.boxes:
            top = b.center[2] + b.half[2]
            if b.kind == "floor" and band[0] - 1.0 < top <= band[0]:
                (x, y), (hx, hy) = b.center[:2], b.half[:2]
                ax.add_patch(Polygon([[x - hx, y - hy], [x + hx, y - hy], [x + hx, y + hy], [x - hx, y + hy]],
                                     color="#e8e8e8", lw=0, zorder=0.5))
    for b in scene.boxes:
        if b.kind in _SKIP or not in_band(b.center[2] - b.half[2], b.center[2] + b.half[2]):
            continue
        hx, hy = b.half[0], b.half[1]
        corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = np.cos(b.yaw), np.sin(b.yaw)
        xy = corners @ np.array([[c, s], [-s, c]]) + np.asarray(b.center[:2])
        ax.add_patch(Polygon(xy, closed=True, color=KIND_COLORS.get(b.kind, "#444444"), lw=0, zorder=3))
    for cyl in scene.cylinders:
        color = KIND_COLORS.get(cyl.kind, "#2f7f7f")
        if cyl.axis == "z":
            if in_band(cyl.center[2] - cyl.half_length, cyl.center[2] + cyl.half_length):
                ax.add_patch(Circle(cyl.center[:2], cyl.radius, color=color, lw=0, zorder=3))
        elif in_band(cyl.center[2] - cyl.radius, cyl.center[2] + cyl.radius):
            hx, hy = (cyl.half_length, cyl.radius) if cyl.axis == "x" else (cyl.radius, cyl.half_length)
            x, y = cyl.center[:2]
            ax.add_patch(Polygon([[x - hx, y - hy], [x + hx, y - hy], [x + hx, y + hy], [x - hx, y + hy]],
                                 color=color, lw=0, alpha=0.8, zorder=3))
    if scene.meshes:
        lo_z = band[0] if band is not None else scene.floor_z + 0.5
        hi_z = band[1] if band is not None else scene.floor_z + 2.0
        draw_sections(ax, scene, np.linspace(lo_z, hi_z, 3))


def mesh_sections(scene, heights) -> np.ndarray:
    """Segments (K, 2, 2) of the scene's meshes cut by horizontal planes at ``heights`` (absolute z):
    the walls as a floor plan shows them, not every triangle's edge."""
    import trimesh
    from trimesh.intersections import mesh_multiplane

    out = []
    for m in scene.meshes:
        mesh = trimesh.Trimesh(np.asarray(m.vertices, float), np.asarray(m.faces), process=False)
        z0 = float(np.min(heights))
        lines, _, _ = mesh_multiplane(mesh, [0.0, 0.0, z0], [0.0, 0.0, 1.0], np.asarray(heights, float) - z0)
        out += [seg[:, :, :2] for seg in lines if len(seg)]
    return np.concatenate(out) if out else np.zeros((0, 2, 2))


def draw_sections(ax, scene, heights) -> None:
    from matplotlib.collections import LineCollection

    segs = mesh_sections(scene, heights)
    ax.add_collection(LineCollection(segs, colors=KIND_COLORS["mesh"], linewidths=1.6, zorder=3))


def draw_pose(ax, x: float, y: float, yaw: float, color: str = "#d62728", label: str | None = None,
              length: float = 0.6) -> None:
    ax.plot([x], [y], "o", color=color, ms=7, zorder=6, label=label)
    ax.arrow(x, y, length * np.cos(yaw), length * np.sin(yaw), width=0.04, color=color, zorder=6,
             length_includes_head=True)


def draw_mask(ax, grid, mask2d: np.ndarray, color: tuple, alpha: float = 0.35, zorder: int = 1) -> None:
    """Overlay a boolean xy mask defined on ``grid`` (first two axes)."""
    rgba = np.zeros(mask2d.shape[::-1] + (4,))
    rgba[..., :3] = color
    rgba[..., 3] = alpha * mask2d.T
    x0, y0 = grid.origin[0], grid.origin[1]
    x1, y1 = x0 + grid.shape[0] * grid.voxel, y0 + grid.shape[1] * grid.voxel
    ax.imshow(rgba, origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest", zorder=zorder)


def scene_figure(scene, title: str | None = None, band: tuple[float, float] | None = None,
                 reference=None, observed: np.ndarray | None = None,
                 trajectory: np.ndarray | None = None, start: tuple | None = None):
    """A matplotlib figure of the scene seen from above.

    ``reference`` (a :class:`caveat.sim.coverage.CoverageReference`) is shaded blue, ``observed``
    voxels green; ``trajectory`` (T, >=2) is drawn as a line; ``start`` is (x, y, z, yaw).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = scene.bounds
    ext = np.asarray(hi) - np.asarray(lo)
    w = 9.0
    fig, ax = plt.subplots(figsize=(w, max(3.0, w * ext[1] / max(ext[0], 1e-6)) + 0.6))
    if reference is not None:
        layers = slice(None)
        if band is not None:  # the reference's layers inside the band (a storey of a building)
            zc = reference.grid.origin[2] + (np.arange(reference.grid.shape[2]) + 0.5) * reference.grid.voxel
            layers = (zc >= band[0]) & (zc <= band[1])
        draw_mask(ax, reference.grid, reference.mask[:, :, layers].any(axis=2), (0.2, 0.4, 0.9), alpha=0.18)
        if observed is not None:
            seen = (observed.astype(bool) & reference.mask)[:, :, layers].any(axis=2)
            draw_mask(ax, reference.grid, seen, (0.1, 0.7, 0.2), alpha=0.45, zorder=2)
    draw_scene(ax, scene, band)
    if trajectory is not None and len(trajectory):
        tr = np.asarray(trajectory)
        ax.plot(tr[:, 0], tr[:, 1], "-", color="#1f3fbf", lw=1.5, zorder=5, label="trajectory")
    s = scene.start if start is None else start
    draw_pose(ax, s[0], s[1], s[3], label="start")
    for o in scene.openings:
        if band is None or band[0] - 1.0 <= o.z <= band[1]:  # the doors of the band's storey
            ax.plot([o.center[0]], [o.center[1]], "s", color="#2ca02c", ms=3, zorder=4)
    ax.set_xlim(lo[0] - 0.4, hi[0] + 0.4)
    ax.set_ylim(lo[1] - 0.4, hi[1] + 0.4)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.2)
    ax.set_title(title or f"{scene.family} (seed {scene.seed})")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
