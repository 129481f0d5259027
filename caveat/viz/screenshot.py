"""``python -m caveat.viz.screenshot FILE.rrd OUT.png [--size 1600x1000] [--port 9877]``: a picture of
a recording in the installed Rerun viewer, laid out by its blueprint, paused at the end of the trial.

The viewer runs headless (no window, no X server) on any Vulkan driver: on a CPU machine, Mesa's
lavapipe (Debian's ``mesa-vulkan-drivers``). While it runs, its server listens on 127.0.0.1:``--port``
only. The picture is stored as a 256-colour PNG, small enough for docs/.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from caveat.errors import ConfigError, user_errors
from caveat.viz.blueprint import TIMELINE

LOAD_S = 60.0  # s: how long the viewer may take to load the recording
SETTLE_S = 3.0  # s: frames painted after the seek, before the picture (requests are not ordered with drawing)


def viewer_executable() -> str:
    """The ``rerun`` viewer installed beside this Python (a virtual environment's bin/), else on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if found is None:
        raise ConfigError("no Rerun viewer found (the [viz] extra installs it: pip install -e .[viz])")
    return found


def screenshot(path: str | Path, out: str | Path, size: str = "1600x1000", port: int = 9877) -> Path:
    """Open the recording ``path`` in a headless viewer, seek to the end of ``TIMELINE`` (paused) and
    write what the viewer shows to the PNG ``out``."""
    import rerun as rr
    from PIL import Image

    path, out = Path(path).resolve(), Path(out)
    if not path.is_file():
        raise ConfigError(f"{path} is not a recording file")
    viewer = rr.Viewer.spawn(headless=True, port=port, executable_path=viewer_executable(),
                             extra_args=["--bind", "127.0.0.1", "--window-size", size])
    try:
        store = viewer.open(str(path)).store_ids[0]
        end = _timeline_end(viewer, store)
        viewer.set_time(TIMELINE, sequence=end, play_state="paused", recording=store)
        time.sleep(SETTLE_S)
        raw = out.with_suffix(".raw.png").resolve()
        viewer.save_screenshot(str(raw))  # written by the viewer process
    finally:
        viewer.quit()
    Image.open(raw).convert("RGB").quantize(colors=256).save(out, optimize=True)
    raw.unlink()
    return out


def _timeline_end(viewer, store: str) -> int:
    """The last time on ``TIMELINE`` of the recording ``store``, once the viewer has loaded it."""
    deadline = time.monotonic() + LOAD_S
    while time.monotonic() < deadline:
        state = viewer.get_state()
        for rec in state.recordings:
            timelines = {t.name: t for t in rec.timelines}
            if rec.store_id == store and not state.loading and TIMELINE in timelines:
                return int(timelines[TIMELINE].end)
        time.sleep(0.5)
    raise ConfigError(f"the viewer did not load a {TIMELINE} timeline within {LOAD_S:.0f} s: is it a caveat recording?")


@user_errors
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m caveat.viz.screenshot", description=__doc__.split("\n\n")[0])
    p.add_argument("recording", help="a .rrd file caveat wrote")
    p.add_argument("out", help="the PNG to write")
    p.add_argument("--size", default="1600x1000", help="viewer size in pixels, WxH (default 1600x1000)")
    p.add_argument("--port", type=int, default=9877, help="the viewer's port on 127.0.0.1 (default 9877)")
    a = p.parse_args(argv)
    out = screenshot(a.recording, a.out, a.size, a.port)
    print(f"wrote {out} ({out.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
