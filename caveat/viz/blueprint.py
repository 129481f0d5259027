"""The layout a caveat recording opens with: the Rerun blueprint saved in every ``.rrd``.

| view | kind | origin | shows |
|---|---|---|---|
| ``scene`` | Spatial3DView | ``world`` | mesh, OS-2 points, UAV, trajectory, plans; the eye frames the scene |
| ``camera`` | Spatial2DView | ``camera`` | the grey camera |
| ``SDF slice`` | Spatial2DView | ``sdf`` | the local SDF of the step's scan |
| ``coverage`` | TimeSeriesView | ``metrics`` | coverage (%), against the ``distance_cm`` timeline |
| ``trial`` | TextDocumentView | ``trial`` | the trial's description |
| ``events`` | TextLogView | ``events`` | fallbacks and perturbed steps |

Each view takes ``$origin/**`` and the origins are disjoint, so no image is drawn over another (without
a blueprint, Rerun's heuristics put the camera and the SDF slice in one 2-D view at ``/``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

TIMELINE = "distance_cm"  # the coverage plot then reads as the protocol's coverage-against-distance curve
PLAYBACK_FPS = 100  # ticks of TIMELINE (cm) a second: playback at 1 m of flight a second
VIEWS = {  # name -> (view class identifier, origin); the table above
    "scene": ("3D", "world"),
    "camera": ("2D", "camera"),
    "SDF slice": ("2D", "sdf"),
    "coverage": ("TimeSeries", "metrics"),
    "trial": ("TextDocument", "trial"),
    "events": ("TextLog", "events"),
}


def eye(vertices: np.ndarray | None) -> tuple[list[float], list[float]] | None:
    """An orbit eye (position, look target), world frame, metres, that frames the scene's bounding box
    ``vertices`` (N, 3) from the south, above it, looking down at about 50 degrees."""
    if vertices is None or len(vertices) == 0:
        return None
    lo, hi = np.min(vertices, axis=0), np.max(vertices, axis=0)
    centre, size = (lo + hi) / 2, float(np.max(hi[:2] - lo[:2]))
    target = [float(centre[0]), float(centre[1]), float(lo[2])]
    return [target[0] - 0.2 * size, target[1] - 0.85 * size, target[2] + size], target


def trial_blueprint(vertices: np.ndarray | None = None):
    """The blueprint of one trial or episode: the 3-D scene on the left, the two images, the coverage
    plot and the text on the right. ``vertices`` (N, 3): the scene mesh, to frame the 3-D view."""
    import rerun.blueprint as rrb

    framed = eye(vertices)
    controls = rrb.EyeControls3D(position=framed[0], look_target=framed[1], eye_up=[0, 0, 1]) if framed else None
    view = {name: origin for name, (_, origin) in VIEWS.items()}
    whole = rrb.TimeRangeBoundary.infinite()  # the coverage plot spans the whole trial, 0-100 %
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="scene", origin=view["scene"], eye_controls=controls),
            rrb.Vertical(
                rrb.Horizontal(rrb.Spatial2DView(name="camera", origin=view["camera"]),
                               rrb.Spatial2DView(name="SDF slice", origin=view["SDF slice"])),
                rrb.TimeSeriesView(name="coverage", origin=view["coverage"], axis_y=rrb.ScalarAxis(range=(0, 100)),
                                   axis_x=rrb.TimeAxis(view_range=rrb.TimeRange(start=whole, end=whole))),
                rrb.Tabs(rrb.TextDocumentView(name="trial", origin=view["trial"]),
                         rrb.TextLogView(name="events", origin=view["events"])),
                row_shares=[2, 2, 1.5],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, fps=PLAYBACK_FPS),
        auto_views=False,
    )


def read_views(path: str | Path) -> dict[str, dict[str, object]]:
    """The views of the blueprint saved in the recording ``path``, read back with Rerun's RRD reader:
    ``{name: {"class": "3D" | "2D" | ..., "origin": entity path, "contents": [query, ...],
    "eye": (position, look target) or None}}``; empty when the file holds no blueprint."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    fields: dict[str, dict[str, list]] = {}  # view id -> {component: its last value}
    for store in reader.blueprints():
        for chunk in reader.stream(store=store).to_chunks():
            parts = chunk.entity_path.strip("/").split("/")
            if parts[0] != "view" or len(parts) < 2:
                continue
            batch = chunk.to_record_batch()
            for column in batch.schema.names:
                values = [v for v in batch.column(column).to_pylist() if v]
                if ":" in column and values:
                    fields.setdefault(parts[1], {})[column.rsplit(":", 1)[-1]] = values[-1]
    views = {}
    for f in fields.values():
        if "display_name" in f and "class_identifier" in f:
            eye_ = (f["position"][0], f["look_target"][0]) if "position" in f and "look_target" in f else None
            views[str(f["display_name"][0])] = {"class": str(f["class_identifier"][0]),
                                                "origin": str(f["space_origin"][0]),
                                                "contents": list(f.get("query", [])), "eye": eye_}
    return views
