"""docs/studies/candidates/candidates.py: issue 12's candidates on one yardstick (docs/studies/candidates.md)."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]  # the repository, wherever pytest runs from
SPEC = importlib.util.spec_from_file_location("candidates", ROOT / "docs/studies/candidates/candidates.py")
candidates = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(candidates)


def folder(path: Path, variants: dict[str, list[float]], scene0: int = 100) -> Path:
    """An evaluation folder whose variants flew the same trials (index, seed, scene, start), with these AUCs."""
    out = {}
    for name, aucs in variants.items():
        trials = [{"index": i, "seed": i, "scene_seed": scene0 + i // 2, "start": [float(i), 0.0, 1.2, 0.0]}
                  for i in range(len(aucs))]
        out[name] = {"per_trial": trials, "auc_per_trial": list(aucs), "auc": float(np.mean(aucs))}
    path.mkdir(parents=True)
    (path / "summary.json").write_text(json.dumps({"variants": out}))
    return path


def run(monkeypatch, argv: list[str]) -> int:
    monkeypatch.setattr(sys, "argv", ["candidates.py", *argv])
    return candidates.main()


def test_rows_hold_the_means_and_the_paired_differences(tmp_path, monkeypatch, capsys):
    rng = np.random.default_rng(0)
    eb, ea = rng.uniform(70, 90, 8), rng.uniform(70, 90, 8)
    folder(tmp_path / "base_B", {"caveat": eb - 10, "expert": eb})
    folder(tmp_path / "base_A", {"caveat": ea - 5, "expert": ea}, scene0=200)
    pb, pa = eb - 10 + rng.normal(2, 1, 8), ea - 5 + rng.normal(-1, 1, 8)
    folder(tmp_path / "new_B", {"caveat": pb})
    folder(tmp_path / "new_A", {"caveat": pa}, scene0=200)
    png = tmp_path / "plot.png"
    code = run(monkeypatch, [str(png), "--against", "ref",
                             "--expert", f"{tmp_path}/base_B@expert", f"{tmp_path}/base_A@expert",
                             f"ref=the reference:{tmp_path}/base_B:{tmp_path}/base_A",
                             f"new=a change:{tmp_path}/new_B:{tmp_path}/new_A"])
    assert code == 0 and png.stat().st_size > 0
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in capsys.readouterr().out.splitlines() if line.startswith("| ") and "---" not in line}
    what, b, a, both, gap_b, gap_a = rows["new"]
    assert what == "a change" and b == f"{pb.mean():.1f}" and a == f"{pa.mean():.1f}"
    both_diff = np.r_[pb - (eb - 10), pa - (ea - 5)].mean()  # the 16 trials of both families, paired
    assert both.startswith(f"{both_diff:+.1f} [")
    assert gap_b.startswith(f"{(pb - eb).mean():+.1f} [") and gap_a.startswith(f"{(pa - ea).mean():+.1f} [")
    lo, hi = (float(x) for x in gap_b.split("[")[1].rstrip("]").split(","))
    assert lo < (pb - eb).mean() < hi
    assert rows["ref"][3] == ""  # the reference is not paired with itself
    assert rows["expert"][1:3] == [f"{eb.mean():.1f}", f"{ea.mean():.1f}"]


def test_bad_arguments_name_the_problem(tmp_path, monkeypatch, capsys):
    folder(tmp_path / "B", {"caveat": [50.0, 60.0], "expert": [70.0, 80.0]})
    folder(tmp_path / "A", {"caveat": [50.0, 60.0], "expert": [70.0, 80.0]}, scene0=200)
    common = [str(tmp_path / "p.png"), "--expert", f"{tmp_path}/B@expert", f"{tmp_path}/A@expert"]
    assert run(monkeypatch, [*common, "--against", "x", "x=ok:only-one-folder"]) == 2
    assert "is not NAME=WHAT:B_DIR" in capsys.readouterr().err
    assert run(monkeypatch, [*common, "--against", "y", f"x=ok:{tmp_path}/B:{tmp_path}/A"]) == 2
    assert "--against 'y' names no candidate (given: x)" in capsys.readouterr().err
    assert run(monkeypatch, [*common, "--against", "x", f"x=ok:{tmp_path}/B:{tmp_path}/missing"]) == 2
    assert "holds no summary.json" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: --against is required
        run(monkeypatch, [*common, f"x=ok:{tmp_path}/B:{tmp_path}/A"])
