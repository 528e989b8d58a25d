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
back to the checkpoint's iteration first (it is written before the checkpoint, so it always holds the
checkpoint's iterations).

Before anything is written or removed, everything is checked: the run folder (a finished run, `model.pt`
and no `checkpoint.pt`, is never replaced without `overwrite`; a checkpoint without its training state, or
a log that is not one row per iteration 0..k-1, is an error naming the file), the config, the data (the
checkpoint records `data_fingerprints`: annotations, frame cache, real data; `--resume` on other data is
refused, naming both), and the iterations (`--resume` to fewer iterations than the checkpoint's is
refused). A write that fails (a full disk) is one InputError and leaves no temporary file; Ctrl-C raises
`Interrupted` saying which iteration's checkpoint is saved where, and how to resume.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError, Problem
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
PLOT = "loss.png"
SUMMARY = "summary.json"
RUN_FILES = (CHECKPOINT, MODEL, LOG, PLOT, SUMMARY)
# the fixed temporary names of the run's files (a kill -9 may leave one; the next run removes it)
TEMPS = {CHECKPOINT: f"{CHECKPOINT}.tmp", MODEL: f"{MODEL}.tmp", LOG: f"{LOG}.tmp", PLOT: f"{PLOT}.tmp.png"}
LOG_NUMBERS = ("loss", "seg", "tck", "lr", "seconds")  # besides "iteration", in every log row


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
    """The log's rows of iterations 0..upto-1, which it must hold first, in order (later rows, written
    before a checkpoint that never came, are dropped unread). InputError naming the file and line
    otherwise."""
    if upto == 0:
        return []
    src = str(path)
    if not path.is_file():
        raise InputError(f"{path}: missing; the checkpoint is at iteration {upto}, so the log should hold "
                         f"iterations 0..{upto - 1} (--overwrite starts the run over)")
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the training log ({exc})") from None
    rows: list[dict] = []
    problems: list[Problem] = []
    for n, line in enumerate(lines, 1):
        if len(rows) == upto and not problems:  # the rest (after the checkpoint) is dropped unread
            break
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            problems.append(Problem(src, f"line {n}", "one JSON object per line", f"{exc.msg} (truncated?)"))
            continue
        it = row.get("iteration") if isinstance(row, dict) else None
        if type(it) is not int:
            problems.append(Problem(src, f"line {n}.iteration", "an integer", repr(it)[:60]))
            continue
        bad = [k for k in LOG_NUMBERS if not isinstance(row.get(k), (int, float)) or isinstance(row[k], bool)]
        if bad:
            problems.append(Problem(src, f"line {n}", f"numbers {', '.join(LOG_NUMBERS)}",
                                    f"none or not a number for {', '.join(bad)}"))
            continue
        if it < upto:
            rows.append(row)
    if not problems and [r["iteration"] for r in rows] != list(range(upto)):
        got = [r["iteration"] for r in rows]
        problems.append(Problem(src, "iteration", f"one row for each of 0..{upto - 1} in order (the "
                                "checkpoint's iterations)", f"{len(got)} row(s): {_ranges(got)}"))
    if problems:
        raise InputError(f"{path}: damaged training log ({len(problems)} problem(s)); --overwrite starts the "
                         "run over", problems)
    return rows


def _ranges(values: list[int]) -> str:
    out: list[str] = []
    for v in values:
        if out and out[-1].rpartition("..")[2] == str(v - 1):
            out[-1] = f"{out[-1].partition('..')[0]}..{v}"
        else:
            out.append(str(v))
    text = ", ".join(out[:6]) + (", ..." if len(out) > 6 else "")
    return text or "none"


@contextmanager
def _writing(path: Path, tmp: Path | None = None) -> Iterator[None]:
    """Around one write of a run file: the temporary file goes whatever happens (Ctrl-C included), and a
    failed write (a full disk) is one InputError naming the file."""
    try:
        yield
    except BaseException as exc:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        if isinstance(exc, (OSError, RuntimeError)):
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc).splitlines()[0]
            raise InputError(f"{path}: cannot write ({why})") from None
        raise


def _save(path: Path, payload: dict) -> None:
    with _writing(path, path.with_name(TEMPS[path.name])):
        save_checkpoint(path, payload)


def _write_log(path: Path, rows: list[dict]) -> None:
    tmp = path.with_name(TEMPS[LOG])
    with _writing(path, tmp):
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
    try:
        with _writing(path, tmp):
            fig.savefig(tmp)
            tmp.replace(path)
    finally:
        plt.close(fig)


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


def _run_folder_problems(out: Path, resume: bool, overwrite: bool) -> None:
    """Refuse to replace or mix with another run: checks only, nothing written."""
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: --out must be a run folder, found a file")
    present = [n for n in RUN_FILES if (out / n).exists()]
    if overwrite or not present:
        return
    ckpt = out / CHECKPOINT
    if not resume and not ckpt.exists():
        what = "a finished training run" if (out / MODEL).exists() else "files of a training run"
        raise InputError(
            f"{out}: {what} is already here ({', '.join(present)}) and no {CHECKPOINT} to resume from; pass "
            "--overwrite to replace it, or give another --out"
        )
    if not resume:
        raise InputError(
            f"{ckpt}: a training run is already here ({', '.join(present)}); pass --resume to continue it "
            "or --overwrite to start over"
        )
    if not ckpt.exists():
        raise InputError(
            f"{ckpt}: not found, so there is no run to resume, but {out} holds {', '.join(present)} of "
            "another run; pass --overwrite to discard it and start over"
        )


def _training_state(path: Path, data: dict) -> tuple[int, dict, dict | None]:
    """(iteration, optimizer state, data fingerprints or None) of a checkpoint.pt."""
    state = data.get("train")
    if not isinstance(state, dict):
        raise InputError(
            f"{path}: no training state (expected 'train': {{iteration, optimizer}}, found "
            f"{type(state).__name__}): a finished model.pt copied over it? Only `eagle train`'s "
            "checkpoint.pt can be resumed (--overwrite starts over)"
        )
    it, opt = state.get("iteration"), state.get("optimizer")
    if type(it) is not int or it < 0 or not isinstance(opt, dict):
        raise InputError(
            f"{path}: damaged training state (expected an iteration >= 0 and the optimizer state, found "
            f"iteration {it!r}, optimizer {type(opt).__name__})"
        )
    fps = state.get("data")
    return it, opt, fps if isinstance(fps, dict) else None


def _fingerprint_problems(path: Path, saved: dict | None, now: dict | None) -> list[Problem]:
    if now is None:
        return []
    if saved is None:
        print(f"warning: {path} records no data fingerprints (written before eagle-vq recorded them), so "
              "nothing checks that this --resume trains on the run's data", file=sys.stderr)
        return []
    option = {"annotations": "--annotations", "cache": "--cache", "real": "--real"}
    return [
        Problem(str(path), f"train.data.{k}", f"{saved.get(k)} (the run's {option.get(k, k)})",
                f"{now.get(k)} (the {option.get(k, k)} given now)")
        for k in sorted(set(saved) | set(now)) if saved.get(k) != now.get(k)
    ]


def _interrupted(ckpt: Path, saved_at: int | None, at: int, total: int, every: int,
                 resume_hint: str | None) -> Exception:
    from eagle_cli.inputs import Interrupted

    how = resume_hint or "the same command with --resume"
    if saved_at is None:
        saved = (f"nothing is saved yet (the first checkpoint comes after iteration {min(every, total)}); "
                 f"to start again: {how}")
    else:
        redone = f"iteration {saved_at} is" if at == saved_at + 1 else f"iterations {saved_at}..{at - 1} are"
        redo = f"; {redone} redone on resume, with the same result" if at > saved_at else ""
        saved = (f"{ckpt} holds the run after iteration {saved_at} of {total} (checkpoints every {every}"
                 f"{redo}). Resume with:\n  {how}")
    return Interrupted(f"interrupted during iteration {at}: {saved}")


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
    data_fingerprints: dict[str, str | None] | None = None,
    resume_hint: str | None = None,
) -> TrainSummary:
    """Train EagleWeights on episodes of `synth` and `real`; see the module docstring for RUN_DIR.
    `stop_after` (tests: a simulated crash) stops after that many iterations of this call.
    `data_fingerprints` ({annotations, cache, real}: eagle_cli.train.data) are saved in the checkpoint and
    compared on `resume`; `resume_hint` is the command that resumes, for the Ctrl-C message."""
    from eagle_cli.model.localizer import EagleLocalizer

    out = Path(out)
    ckpt_path = out / CHECKPOINT
    _run_folder_problems(out, resume, overwrite)
    if not (synth or real):
        raise InputError("no training sequences: give --annotations with --cache, and/or --real")
    cfg = cfg.model_copy(update={"fusion": cfg.fusion.model_copy(update={"checkpoint": None})})
    tcfg = config_for_training(cfg)
    set_torch_threads(cfg.runner.torch_threads)
    loc = EagleLocalizer(tcfg, backbone)  # before the seed: the weights' draws start right after it
    torch.manual_seed(cfg.train.seed)
    channels = loc.backbone.channels if cfg.train.feature_adapter else 0
    weights = EagleWeights(cfg, adapter_channels=channels, adapter_hidden=cfg.train.adapter_hidden)
    opt = torch.optim.AdamW(weights.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)
    total = cfg.train.iterations
    start = 0
    rows: list[dict] = []
    saved_at: int | None = None  # the iteration checkpoint.pt holds
    if resume and ckpt_path.exists():  # every check before anything is written
        data = read_checkpoint(ckpt_path)
        start, opt_state, saved_fps = _training_state(ckpt_path, data)
        if not isinstance(data["config"], dict):
            raise InputError(f"{ckpt_path}: checkpoint entry 'config': expected the run's config (an "
                             f"object), found {type(data['config']).__name__}")
        diffs = _diff_keys(_comparable(data["config"]), _comparable(cfg.model_dump(mode="json")))
        if diffs:
            raise InputError(f"{ckpt_path}: --resume with a different config", diffs[:20])
        fp_problems = _fingerprint_problems(ckpt_path, saved_fps, data_fingerprints)
        if fp_problems:
            raise InputError(f"{ckpt_path}: --resume with other training data than the run's (the run's "
                             "fingerprint, then the one given now)", fp_problems)
        if start > total:
            raise InputError(
                f"{ckpt_path}: --resume to {total} iterations, but the checkpoint is at iteration {start}; a "
                f"run cannot go back: give --iterations {start} or more, or --overwrite to start over"
            )
        rows = _read_log(out / LOG, start)
        try:
            weights.load_state_dict(data["state_dict"])
            opt.load_state_dict(opt_state)
        except (RuntimeError, ValueError, KeyError, TypeError) as exc:
            raise InputError(f"{ckpt_path}: the checkpoint does not fit this model "
                             f"({str(exc).splitlines()[0]})") from None
        saved_at = start
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the run folder ({exc.strerror or exc})") from None
    for name in TEMPS.values():  # left by a kill -9 during a write
        (out / name).unlink(missing_ok=True)
    if overwrite:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
    loc.attach_weights(weights, differentiable=True)
    store = FeatureStore(loc, cfg.train.feature_cache_mb * 2**20)
    weights.train()

    def save(iteration: int) -> None:
        nonlocal saved_at
        state: dict[str, Any] = {"iteration": iteration, "optimizer": opt.state_dict()}
        if data_fingerprints is not None:
            state["data"] = dict(data_fingerprints)
        _write_log(out / LOG, rows)  # first: the log always holds the checkpoint's iterations
        _save(ckpt_path, checkpoint_payload(weights, cfg, state))
        saved_at = iteration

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
    i = start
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
    except KeyboardInterrupt:
        raise _interrupted(ckpt_path, saved_at, i, total, cfg.train.checkpoint_every, resume_hint) from None
    finally:
        if progress is not None:
            progress.stop()
    seconds = time.perf_counter() - t_start
    finished = bool(rows) and rows[-1]["iteration"] + 1 >= total
    tail = rows[-max(1, min(len(rows), 100)) :]
    final = {k: float(sum(r[k] for r in tail) / len(tail)) for k in ("loss", "seg", "tck")} if tail else {}
    if finished:
        _save(out / MODEL, checkpoint_payload(weights.eval(), cfg))
        plot_losses(rows, out / PLOT)
        with _writing(out / SUMMARY):
            atomic_write_json(
                out / SUMMARY,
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
                    "data_fingerprints": data_fingerprints,
                },
            )
    return TrainSummary(len(rows), seconds, final, out)
