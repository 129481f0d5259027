"""``python -m caveat.viz DEMO_FILE [--episode I] [--out FILE.rrd]``: one demonstration as a Rerun
recording (the ``[viz]`` extra); open it with ``rerun FILE.rrd``. Evaluation trials:
``python -m caveat.eval ... record=rerun``."""

from __future__ import annotations

import argparse

from caveat.errors import user_errors


@user_errors
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m caveat.viz", description=__doc__.split("\n\n")[0])
    p.add_argument("demo", help="a caveat demo file (HDF5)")
    p.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    p.add_argument("--out", default=None, help="the .rrd to write (default: beside the demo file); an existing "
                   "file is replaced only if it is a recording caveat wrote")
    a = p.parse_args(argv)
    from caveat.viz.recording import record_demo

    out = record_demo(a.demo, a.episode, a.out)
    print(f"wrote {out}; open it with: rerun {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
