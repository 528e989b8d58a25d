"""The training loop of `eagle train`: episodes, AdamW with linear warm-up and decay, atomic checkpoints,
bit-for-bit resume, a JSONL log and a PNG of the loss curves.

RUN_DIR holds:
- `checkpoint.pt`: weights, config, backbone, format version and the training state (iteration, AdamW
  state), rewritten atomically every `train.checkpoint_every` iterations and at the end;
- `model.pt`: the finished model (the same without the training state), written at the end;
- `log.jsonl`: one line per iteration {iteration, loss, seg, tck, lr, seconds};
- `loss.png`, `summary.json` (at the end).

Resume: episode k depends only on (train.seed, k) and step i runs episodes i*B .. i*B+B-1
(B = train.episodes_per_step), the model's only randomness is its seeded initialisation, and the AdamW
state is restored, so on one CPU a resumed run repeats the uninterrupted one bit for bit. The log is cut
back to the checkpoint's iteration first.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError
from eagle_cli.model.checkpoint import checkpoint_payload, read_checkpoint, save_checkpoint
from eagle_cli.model.learned import EagleWeights
from eagle_cli.train.data import TrainSequence, sample_episode
from eagle_cli.train.episode import FeatureStore, episode_loss
from eagle_cli.utils.io import atomic_write_json
from eagle_cli.utils.threads import set_torch_threads

if TYPE_CHECKING:
    from eagle_cli.model.localizer import EagleLocalizer

CHECKPOINT = "checkpoint.pt"
MODEL = "model.pt"
LOG = "log.jsonl"


@dataclass
class TrainSummary:
    iterations: int
    seconds: float
    final: dict[str, float]
    out: Path


def learning_rate(cfg: EagleConfig, iteration: int) -> float:
    """Linear warm-up to train.lr over warmup_fraction of the run, then linear decay to 0."""
    t = cfg.train
    warm = max(1, int(round(t.warmup_fraction * t.iterations)))
    if iteration < warm:
        return t.lr * (iteration + 1) / warm
    return t.lr * max(0.0, (t.iterations - iteration) / max(1, t.iterations - warm))


def config_for_training(cfg: EagleConfig) -> EagleConfig:
    """The episodes' config: train.n_augment query copies; the weights come from training, not a file."""
    amm = cfg.amm.model_copy(update={"n_augment": cfg.train.n_augment})
    fusion = cfg.fusion.model_copy(update={"checkpoint": None})
    return cfg.model_copy(update={"amm": amm, "fusion": fusion})


def _comparable(cfg_json: dict) -> dict:
    d = json.loads(json.dumps(cfg_json))
    d.get("train", {}).pop("iterations", None)  # a resumed run may be extended
    d.pop("runner", None)
    d.get("backbone", {}).pop("device", None)
    return d


def _diff_keys(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _diff_keys(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: checkpoint {va!r}, now {vb!r}")
    return out


def _read_log(path: Path, upto: int) -> list[dict]:
    if not path.is_file():
        return []
    rows = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    return [r for r in rows if r["iteration"] < upto]


def _write_log(path: Path, rows: list[dict]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    tmp.replace(path)


def plot_losses(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    it = np.array([r["iteration"] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    k = max(1, len(rows) // 50)
    for key, colour in (("loss", "k"), ("seg", "tab:blue"), ("tck", "tab:orange")):
        v = np.array([r[key] for r in rows])
        ax.plot(it, v, color=colour, alpha=0.2, lw=0.8)
        if len(v) >= k:
            smooth = np.convolve(v, np.ones(k) / k, mode="valid")
            ax.plot(it[k - 1 :], smooth, color=colour, lw=1.6, label=f"{key} (mean of {k})")
    ax.set_xlabel("iteration")
    ax.set_ylabel("loss")
    ax.set_title("eagle train: L = L_seg (Lovasz) + rho L_tck (hinge)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)


def step_losses(loc: EagleLocalizer, synth: list[TrainSequence], real: list[TrainSequence],
                tcfg: EagleConfig, store: FeatureStore, step: int) -> dict[str, float]:
    """Backpropagate the mean loss of step `step`'s B = train.episodes_per_step episodes (episodes
    step*B .. step*B+B-1) into the weights' .grad; returns the losses averaged over those episodes. One
    backward per episode keeps one episode's graph in memory at a time."""
    b = tcfg.train.episodes_per_step
    values: dict[str, list[float]] = {}
    for k in range(b):
        ep = sample_episode(synth, real, tcfg.train, step * b + k)
        losses = episode_loss(loc, ep, tcfg.train, store.get)
        (losses["loss"] / b if b > 1 else losses["loss"]).backward()
        for key, v in losses.items():
            values.setdefault(key, []).append(float(v.detach()))
    # the monitors are NaN where an episode has no such frame; a NaN loss stays NaN (divergence check)
    kept = {key: v if key == "loss" else [x for x in v if math.isfinite(x)] for key, v in values.items()}
    return {key: sum(v) / len(v) if v else float("nan") for key, v in kept.items()}


def train(
    cfg: EagleConfig,
    synth: list[TrainSequence],
    real: list[TrainSequence],
    out: Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    show_progress: bool = True,
    stop_after: int | None = None,
    backbone=None,
) -> TrainSummary:
    """Train EagleWeights on episodes of `synth` and `real`; see the module docstring for RUN_DIR.
    `stop_after` (tests: a simulated crash) stops after that many iterations of this call."""
    from eagle_cli.model.localizer import EagleLocalizer

    out = Path(out)
    ckpt_path = out / CHECKPOINT
    if ckpt_path.exists() and not (resume or overwrite):
        raise InputError(
            f"{ckpt_path}: a training run is already here; pass --resume to continue it "
            "or --overwrite to start over"
        )
    if not (synth or real):
        raise InputError("no training sequences: give --annotations with --cache, and/or --real")
    out.mkdir(parents=True, exist_ok=True)
    cfg = cfg.model_copy(update={"fusion": cfg.fusion.model_copy(update={"checkpoint": None})})
    tcfg = config_for_training(cfg)
    set_torch_threads(cfg.runner.torch_threads)
    loc = EagleLocalizer(tcfg, backbone)  # before the seed: the weights' draws start right after it
    torch.manual_seed(cfg.train.seed)
    channels = loc.backbone.channels if cfg.train.feature_adapter else 0
    weights = EagleWeights(cfg, adapter_channels=channels, adapter_hidden=cfg.train.adapter_hidden)
    opt = torch.optim.AdamW(weights.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)
    start = 0
    if resume and ckpt_path.exists():
        data = read_checkpoint(ckpt_path)
        diffs = _diff_keys(_comparable(data["config"]), _comparable(cfg.model_dump(mode="json")))
        if diffs:
            raise InputError(f"{ckpt_path}: --resume with a different config", diffs[:20])
        weights.load_state_dict(data["state_dict"])
        opt.load_state_dict(data["train"]["optimizer"])
        start = int(data["train"]["iteration"])
    elif overwrite:
        for name in (CHECKPOINT, MODEL, LOG, "loss.png", "summary.json"):
            (out / name).unlink(missing_ok=True)
    rows = _read_log(out / LOG, start)
    loc.attach_weights(weights, differentiable=True)
    store = FeatureStore(loc, cfg.train.feature_cache_mb * 2**20)
    weights.train()

    def save(iteration: int) -> None:
        state = {"iteration": iteration, "optimizer": opt.state_dict()}
        save_checkpoint(ckpt_path, checkpoint_payload(weights, cfg, state))
        _write_log(out / LOG, rows)

    total = cfg.train.iterations
    t_start = time.perf_counter()
    progress = None
    if show_progress:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        progress = Progress(
            TextColumn("train"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("loss {task.fields[loss]:.3f}  {task.fields[rate]:.2f} it/s"),
            TimeRemainingColumn(),
        )
        progress.start()
        task = progress.add_task("train", total=total, completed=start, loss=float("nan"), rate=0.0)
    done_here = 0
    try:
        for i in range(start, total):
            t0 = time.perf_counter()
            lr = learning_rate(cfg, i)
            for g in opt.param_groups:
                g["lr"] = lr
            opt.zero_grad(set_to_none=True)
            losses = step_losses(loc, synth, real, tcfg, store, i)
            torch.nn.utils.clip_grad_norm_(weights.parameters(), cfg.train.grad_clip)
            opt.step()
            dt = time.perf_counter() - t0
            row = {
                "iteration": i,
                **losses,
                "lr": lr,
                "seconds": dt,
            }
            if not math.isfinite(row["loss"]):
                raise InputError(f"training diverged at iteration {i} (loss {row['loss']}); lower train.lr")
            rows.append(row)
            if progress is not None:
                progress.update(task, advance=1, loss=row["loss"], rate=1.0 / max(dt, 1e-9))
            if (i + 1) % cfg.train.checkpoint_every == 0 or i + 1 == total:
                save(i + 1)
            done_here += 1
            if stop_after is not None and done_here >= stop_after:
                save(i + 1)
                break
    finally:
        if progress is not None:
            progress.stop()
    seconds = time.perf_counter() - t_start
    finished = bool(rows) and rows[-1]["iteration"] + 1 >= total
    tail = rows[-max(1, min(len(rows), 100)) :]
    final = {k: float(sum(r[k] for r in tail) / len(tail)) for k in ("loss", "seg", "tck")} if tail else {}
    if finished:
        save_checkpoint(out / MODEL, checkpoint_payload(weights.eval(), cfg))
        plot_losses(rows, out / "loss.png")
        atomic_write_json(
            out / "summary.json",
            {
                "iterations": total,
                "seconds_this_call": round(seconds, 1),
                "seconds_total": round(sum(r["seconds"] for r in rows), 1),
                "final_mean_of_last_100": final,
                "first_mean_of_100": {
                    k: float(sum(r[k] for r in rows[:100]) / min(100, len(rows)))
                    for k in ("loss", "seg", "tck")
                },
                "sequences": {"synth": len(synth), "real": [s.name for s in real]},
                "heldout_sequences": list(cfg.train.heldout_sequences),
                "backbone": cfg.backbone.name,
            },
        )
    return TrainSummary(len(rows), seconds, final, out)
