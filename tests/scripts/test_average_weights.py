"""scripts/average_weights.py: the model soups of docs/studies/v2-v3-twice-the-data.md (v1 + v2) and
docs/studies/v9-soup.md (the three seeds of v7)."""

import importlib.util
from pathlib import Path

import pytest
import torch

from caveat.train.checkpoint import load_checkpoint, save_checkpoint

ROOT = Path(__file__).resolve().parents[2]  # the repository, wherever pytest runs from
SPEC = importlib.util.spec_from_file_location("average_weights", ROOT / "scripts/average_weights.py")
average_weights = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(average_weights)


def fake_run(path: Path, seed: int, step: int = 600, normalizer=None, counter: int = 7, ema: bool = True,
             model: dict | None = None) -> Path:
    g = torch.Generator().manual_seed(seed)
    state = {"net.weight": torch.randn(3, 4, generator=g), "net.bias": torch.randn(3, generator=g),
             "normalizer.scale": torch.ones(2) if normalizer is None else normalizer,
             "steps_seen": torch.tensor(counter)}
    raw = {k: v + 1.0 if v.is_floating_point() and "normalizer" not in k else v for k, v in state.items()}
    save_checkpoint(path, step, {"model": raw, "ema": state if ema else None, "optimizer": {"lr": 1e-3},
                                 "config": {"seed": seed, **({"model": model} if model else {})}})
    return path


def test_three_runs_average_to_their_mean_ema_weights(tmp_path):
    runs = [fake_run(tmp_path / f"r{i}", seed=i) for i in range(3)]
    average_weights.main([*map(str, runs), str(tmp_path / "soup")])
    soup, parts = load_checkpoint(tmp_path / "soup"), [load_checkpoint(r) for r in runs]
    for key in ("net.weight", "net.bias"):  # the EMA weights (what evaluates), not the raw ones
        mean = (parts[0]["ema"][key] + parts[1]["ema"][key] + parts[2]["ema"][key]) / 3
        torch.testing.assert_close(soup["ema"][key], mean)
        torch.testing.assert_close(soup["model"][key], mean)
    assert torch.equal(soup["ema"]["normalizer.scale"], torch.ones(2)) and int(soup["ema"]["steps_seen"]) == 7
    assert "optimizer" not in soup and soup["config"] == {"seed": 2} and soup["step"] == 600  # the last run's

    average_weights.main([*map(str, runs), str(tmp_path / "weighted"), "--weights", "2", "0", "2"])
    w = load_checkpoint(tmp_path / "weighted")["ema"]
    for key in ("net.weight", "net.bias"):  # a zero weight leaves a run out
        torch.testing.assert_close(w[key], (parts[0]["ema"][key] + parts[2]["ema"][key]) / 2)
    average_weights.main([str(runs[0]), str(runs[1]), str(tmp_path / "alpha"), "--alpha", "0.25"])
    a = load_checkpoint(tmp_path / "alpha")["ema"]["net.weight"]
    torch.testing.assert_close(a, 0.25 * parts[0]["ema"]["net.weight"] + 0.75 * parts[1]["ema"]["net.weight"])
    average_weights.main([str(runs[0]), str(runs[1]), str(tmp_path / "half")])  # two runs: halves by default
    h = load_checkpoint(tmp_path / "half")["ema"]["net.weight"]
    torch.testing.assert_close(h, (parts[0]["ema"]["net.weight"] + parts[1]["ema"]["net.weight"]) / 2)


def test_runs_without_ema_weights_average_their_raw_weights_and_say_so(tmp_path, capsys):
    a, b = fake_run(tmp_path / "a", 0), fake_run(tmp_path / "b", 1, ema=False)
    average_weights.main([str(a), str(b), str(tmp_path / "soup")])
    raw = [load_checkpoint(r)["model"]["net.bias"] for r in (a, b)]
    torch.testing.assert_close(load_checkpoint(tmp_path / "soup")["ema"]["net.bias"], (raw[0] + raw[1]) / 2)
    assert "raw model weights are averaged" in capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    (["--weights", "1", "1"], "2 values for 3 runs"),
    (["--weights", "1", "-1", "1"], "non-negative"),
    (["--weights", "nan", "1", "1"], "finite"),
    (["--weights", "inf", "1", "1"], "finite"),
    (["--weights", "0", "0", "0"], "positive sum"),
    (["--alpha", "0.5"], "--alpha weighs two runs"),
])
def test_bad_weights_are_refused_with_a_message(tmp_path, extra, message):
    runs = [str(fake_run(tmp_path / f"r{i}", seed=i)) for i in range(3)]
    with pytest.raises(SystemExit, match=message):
        average_weights.main([*runs, str(tmp_path / "soup"), *extra])
    assert not (tmp_path / "soup").exists()


def test_runs_that_cannot_be_averaged_are_refused(tmp_path):
    a, b = fake_run(tmp_path / "a", 0), fake_run(tmp_path / "b", 1, normalizer=torch.full((2,), 2.0))
    with pytest.raises(SystemExit, match="normalizer.scale differs between run 1 and run 2"):
        average_weights.main([str(a), str(b), str(tmp_path / "soup")])
    with pytest.raises(SystemExit, match="named twice"):  # also as a folder and as its checkpoint file
        average_weights.main([str(a), str(load_checkpoint(a)["path"]), str(tmp_path / "soup")])
    with pytest.raises(SystemExit, match="steps_seen differs between run 1 and run 2"):  # a non-float buffer
        average_weights.main([str(a), str(fake_run(tmp_path / "d", 3, counter=8)), str(tmp_path / "soup")])
    strides = [fake_run(tmp_path / f"s{s}", s, model={"trail": 4, "trail_stride": s}) for s in (2, 3)]
    with pytest.raises(SystemExit, match=r"differ in model \['trail_stride'\]"):  # same weights' shapes
        average_weights.main([*map(str, strides), str(tmp_path / "soup")])
    with pytest.raises(SystemExit, match="at least two run folders"):
        average_weights.main([str(a), str(tmp_path / "soup")])
    with pytest.raises(SystemExit, match="already holds checkpoints"):
        average_weights.main([str(a), str(fake_run(tmp_path / "c", 2)), str(b)])
    with pytest.raises(SystemExit, match="no checkpoint"):
        average_weights.main([str(a), str(tmp_path / "missing"), str(tmp_path / "soup")])
