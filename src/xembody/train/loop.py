"""The training loop: one process, or many under ``torchrun`` (DDP; gloo on CPU, NCCL on GPU).

:func:`train` builds the model, its EMA, the optimizer and the LR schedule (:class:`Learner`),
resumes them from a checkpoint if asked, and runs :func:`optimizer_step` once per step on the
micro-batches the indexed loader delivers, logging, validating and saving on schedule. What
the loop guarantees (one schedule step per optimizer step, the loss normalized by global
counts, exact resume, EMA validation on held-out episodes) is in docs/training.md; the defects
of the authors' release it avoids are in docs/design-notes.md.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch.optim.swa_utils import AveragedModel
from tqdm import tqdm

from xembody.config import ConfigError, to_dict
from xembody.data.frame_cache import FrameCacheError, check_plan
from xembody.data.loader import make_loader
from xembody.data.mixture import Mixture, MixtureConfig, NoiseDraws
from xembody.models.config import ModelConfig
from xembody.models.policy_model import PolicyModel
from xembody.train import checkpoint as ckpt
from xembody.train.config import TrainConfig
from xembody.train.resume import clean_stale_temp_dirs, resume_from, train_state
from xembody.train.runtime import Runtime, all_reduce, setup_runtime, to_device
from xembody.train.validation import validate

log = logging.getLogger(__name__)

def lr_factor(step: int, warmup: int, total: int, min_ratio: float) -> float:
    """Linear warmup to 1 over ``warmup`` steps, then cosine to ``min_ratio`` at ``total``."""
    if warmup > 0 and step < warmup:
        return (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * progress))


def ema_with_warmup(decay: float):
    """EMA update for ``AveragedModel`` whose decay ramps up as ``min(decay, (1+n)/(10+n))``.

    Integer buffers are copied from the model. Why a ramp: docs/training.md ("EMA").
    """

    @torch.no_grad()
    def update(ema_params, params, num_averaged):
        n = float(num_averaged)
        rate = 1.0 - min(decay, (1.0 + n) / (10.0 + n))
        if torch.is_floating_point(ema_params[0]):
            torch._foreach_lerp_(ema_params, params, rate)
        else:  # integer buffers (step counters) follow the model
            for ema, current in zip(ema_params, params):
                ema.copy_(current)

    return update


@dataclass
class Learner:
    """What one optimizer step updates: the model's weights (``model``, unwrapped), their EMA,
    the optimizer and the LR schedule; ``wrapped`` is ``model`` or its DDP wrapper (for
    ``no_sync``), ``forward`` the (DDP-wrapped, maybe compiled) training forward."""

    model: PolicyModel
    ema: AveragedModel
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LambdaLR
    wrapped: torch.nn.Module | None = None
    forward: _Forward | None = None

    @classmethod
    def create(cls, config: TrainConfig, model_config: ModelConfig, runtime: Runtime) -> Learner:
        """A fresh model (initialized from ``config.seed``, the same on every rank), its EMA,
        AdamW (fused on GPU) and the warmup-cosine schedule; not yet wrapped (:meth:`wrap`)."""
        torch.manual_seed(config.seed)  # initialization: identical on every rank
        model = PolicyModel(model_config).to(runtime.device)
        if runtime.device.type == "cuda" and config.channels_last:
            model = model.to(memory_format=torch.channels_last)
        ema = AveragedModel(model, multi_avg_fn=ema_with_warmup(config.optim.ema_decay),
                            use_buffers=True)
        optim = config.optim
        optimizer = torch.optim.AdamW(model.parameters(), lr=optim.lr, betas=optim.betas,
                                      weight_decay=optim.weight_decay,
                                      fused=runtime.device.type == "cuda")
        scheduler = torch.optim.lr_scheduler.LambdaLR(
            optimizer, lambda s: lr_factor(s, optim.warmup_steps, config.steps, optim.min_lr_ratio))
        return cls(model, ema, optimizer, scheduler)

    def wrap(self, config: TrainConfig, runtime: Runtime) -> None:
        """Wrap the model in DDP (several ranks) and ``torch.compile`` (``config.compile``);
        after any resume, so that every rank starts from the loaded weights."""
        self.wrapped = self.model
        if runtime.world_size > 1:
            self.wrapped = torch.nn.parallel.DistributedDataParallel(
                self.model,
                device_ids=[runtime.device.index] if runtime.device.type == "cuda" else None)
        self.forward = _compiled(self.wrapped, config)


@dataclass
class StepMetrics:
    """What :func:`optimizer_step` returns for logging: the step's action and distance losses
    (each normalized by its global count, summed over ranks; ``embedding_distance_loss`` is
    the loss of the model's head on z, 0 without ``embedding_distance_head``), the total
    loss, the gradient norm before clipping, and the learning rate the schedule gives the
    NEXT step."""

    action_loss: float
    distance_loss: float
    loss: float
    grad_norm: float
    lr: float
    embedding_distance_loss: float = 0.0


def optimizer_step(learner: Learner, micro_batches: list[dict[str, torch.Tensor]], step: int,
                   config: TrainConfig, model_config: ModelConfig,
                   runtime: Runtime) -> StepMetrics:
    """One optimizer step on this rank's share of the global batch: forward and backward of
    each micro-batch, gradient clipping, the AdamW step, the LR schedule's step, the EMA update.

    ``micro_batches``: the loader's CPU batches of this step (the batch contract of
    :mod:`xembody.models.policy_model`, plus ``noise`` float32 [B, n, K, 7] and ``timesteps``
    int64 [B, n], the diffusion draws each sample made from its own generator, and
    ``dropout_seed`` int64 [B], the key of its dropout masks,
    :class:`~xembody.data.mixture.NoiseDraws`; no randomness of the step comes from a global
    RNG). Their targets are checked on the CPU (ValueError, as
    :meth:`PolicyModel.check_targets`), so the check costs no device sync. A micro-batch's loss
    is its summed action and distance errors divided by the GLOBAL counts
    (:meth:`PolicyModel.loss_counts` over every micro-batch and rank), so the gradient does not
    depend on how the batch is split. Raises FloatingPointError (naming ``step``) for a
    non-finite gradient norm, before the weights change.
    """
    model = learner.model
    world, accum = runtime.world_size, len(micro_batches)
    # 1. check the targets and count what the losses average over, on the CPU, then over ranks
    counts = [0.0, 0.0, 0.0]
    for batch in micro_batches:
        model.check_targets(batch)
        counts = [c + float(n) for c, n in zip(counts, model.loss_counts(batch))]
    action_count, distance_count, embedding_count = all_reduce(counts, runtime)
    # 2. forward and backward of each micro-batch; DDP all-reduces the gradients on the last
    sums = torch.zeros(3, dtype=torch.float64, device=runtime.device)  # the step's losses
    for j, batch in enumerate(micro_batches):
        batch = to_device(batch, runtime.device)
        noise, timesteps = batch.pop("noise"), batch.pop("timesteps")
        if model_config.noise_draws == 1:  # the model's single-draw shapes: [B, K, A], [B]
            noise, timesteps = noise[:, 0], timesteps[:, 0]
        last = world == 1 or j == accum - 1
        sync = contextlib.nullcontext() if last else learner.wrapped.no_sync()
        with sync, torch.autocast(runtime.device.type, dtype=runtime.amp_dtype,
                                  enabled=runtime.amp_dtype is not None):
            terms = learner.forward.step(batch, noise=noise, timesteps=timesteps,
                                         reduction="sum", checked=True)
            action = terms["action_sum"] / max(1.0, action_count)
            distance = terms["distance_sum"] / max(1.0, distance_count)
            embedding = terms["embedding_distance_sum"] / max(1.0, embedding_count)
            # DDP averages gradients over ranks; the global normalization wants their sum
            loss = (action + model_config.distance_weight * (distance + embedding)) * world
            loss.backward()
        sums += torch.stack([action.detach(), distance.detach(), embedding.detach()]).double() * world
    # 3. the gradient norm, clipped; one device sync reads it with the losses
    grad_norm = _clip_gradients(model, config.optim.grad_clip)
    action_part, distance_part, embedding_part, norm = torch.cat(
        [sums, grad_norm.double().view(1)]).tolist()
    if not math.isfinite(norm):
        raise FloatingPointError(f"step {step}: gradient norm is {norm}; stopping "
                                 "(check the data for extreme values or lower optim.lr)")
    # 4. the update: weights, LR schedule, EMA
    learner.optimizer.step()
    learner.optimizer.zero_grad(set_to_none=True)
    learner.scheduler.step()
    learner.ema.update_parameters(model)
    # 5. the losses of the whole global batch, for the logs
    action_part, distance_part, embedding_part = (
        v / world for v in all_reduce([action_part, distance_part, embedding_part], runtime))
    return StepMetrics(action_part, distance_part,
                       action_part + model_config.distance_weight * (distance_part + embedding_part),
                       norm, learner.scheduler.get_last_lr()[0], embedding_part)


def _clip_gradients(model: torch.nn.Module, max_norm: float) -> torch.Tensor:
    """The total gradient norm (0-d, on the gradients' device), after clipping the gradients
    to ``max_norm`` when it is > 0."""
    if max_norm > 0:
        return torch.nn.utils.clip_grad_norm_(model.parameters(), max_norm)
    return torch.linalg.vector_norm(torch.stack(
        [p.grad.norm() for p in model.parameters() if p.grad is not None]))


class Logger:
    """TensorBoard (and optionally wandb) on rank 0; nothing elsewhere."""

    def __init__(self, out: Path, runtime: Runtime, config: TrainConfig):
        self.tb = None
        self.wandb = None
        if not runtime.is_main:
            return
        from torch.utils.tensorboard import SummaryWriter

        self.tb = SummaryWriter(str(out / "tensorboard"))
        if config.wandb_project:
            import wandb  # optional dependency

            self.wandb = wandb.init(project=config.wandb_project, config=to_dict(config), dir=str(out))

    def log(self, values: dict[str, float], step: int) -> None:
        if self.tb is not None:
            for k, v in values.items():
                self.tb.add_scalar(k, v, step)
        if self.wandb is not None:
            self.wandb.log(values, step=step)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()
        if self.wandb is not None:
            self.wandb.finish()


class _Forward:
    """The model's training forward, ``torch.compile``d where ``config.compile`` asks; a
    compiled forward that fails (no C compiler, an unsupported op, a backend error) is logged
    and replaced by the eager model for the rest of the run: the same computation."""

    def __init__(self, model: torch.nn.Module, compiled: torch.nn.Module | None):
        self.model = model
        self.compiled = compiled

    def step(self, *args, **kwargs):
        if self.compiled is not None:
            try:
                return self.compiled(*args, **kwargs)
            except Exception as exc:  # noqa: BLE001 - any backend failure falls back to eager
                log.warning("torch.compile failed (%s: %s); training the eager model instead",
                            type(exc).__name__, str(exc).splitlines()[0] if str(exc) else "")
                self.compiled = None
        return self.model(*args, **kwargs)


def _compiled(model: torch.nn.Module, config: TrainConfig) -> _Forward:
    if not config.compile:
        return _Forward(model, None)
    try:
        return _Forward(model, torch.compile(model))
    except Exception as exc:  # noqa: BLE001
        log.warning("torch.compile unavailable (%s); training the eager model", exc)
        return _Forward(model, None)


def prepare_frame_cache(mixture: Mixture, config: TrainConfig, runtime: Runtime, *,
                        progress: bool = False) -> bool:
    """Serve the mixture's frames from the frame cache as ``config.data.frame_cache`` asks
    (rank 0 builds what is missing, the other ranks wait and open it); returns whether every
    frame a sample may need now comes from it. Samples are the same either way."""
    mode = config.data.frame_cache
    if mode is False:
        return False
    max_bytes = int(config.data.frame_cache_max_gb * 2**30)
    sampling = mixture.sampling
    use, reason = True, ""
    if runtime.is_main:
        try:
            rows = check_plan(mixture.indexes, sampling.image_size, sampling.views, max_bytes)
        except FrameCacheError as exc:
            if mode is True:
                raise
            use, reason = False, str(exc)
        if use:
            missing = sum(r["bytes"] for r in rows if not r["present"])
            total = sum(r["bytes"] for r in rows)
            log.info("frame cache: %.2f GiB for %d camera stream(s), %.2f GiB to build",
                     total / 2**30, len(rows), missing / 2**30)
            mixture.use_frame_cache(build=True, max_bytes=max_bytes, progress=progress)
    if runtime.world_size > 1:
        flag = [use]
        dist.broadcast_object_list(flag, src=0)
        use = bool(flag[0])
        if use and not runtime.is_main:
            mixture.use_frame_cache(build=False)
    if not use:
        log.warning("frame cache off (data.frame_cache: auto): %s; decoding frames from the files",
                    reason)
    return use


def check_dataset_tokens(model_config: ModelConfig, names: list[str], mixture_path) -> None:
    """ConfigError unless ``model.dataset_tokens`` is 0 or the mixture's dataset count (one
    token per ``dataset_id`` the sampler hands out)."""
    n = model_config.dataset_tokens
    if n and n != len(names):
        raise ConfigError(f"model.dataset_tokens: {n}, but the mixture {mixture_path} has "
                          f"{len(names)} dataset(s) {names}; set it to {len(names)} (one token "
                          "per dataset) or 0 (none)")


def train(config: TrainConfig, *, resume: bool = False, progress: bool = True,
          stop_after: int | None = None, allow_config_change: bool = False) -> dict[str, Any]:
    """Run (or resume) training as configured; returns ``{"step", "metrics", "checkpoint"}``:
    the step reached, the last logged metrics (``train/...``, ``val/...``, ``perf/...``) and the
    last checkpoint's path (None on ranks other than 0).

    ``stop_after`` ends this invocation after that many optimizer steps (saving a checkpoint),
    as a time-boxed job or a killed run would; ``resume=True`` later continues it. A resumed
    run whose config differs from the checkpoint's in
    :data:`~xembody.train.resume.RESUME_FIELDS` raises ConfigError unless
    ``allow_config_change``, which records the changes in every later checkpoint's config
    (``resumed_with_changes``). ConfigError also for a ``batch_size`` that is not a multiple
    of ``micro_batch_size`` x ranks; FloatingPointError for a non-finite gradient norm.
    """
    runtime = setup_runtime(config)
    out = Path(config.out_dir)
    ckpt_root = out / "checkpoints"
    model_config, sampling = config.model_config(), config.sampling_config()
    mixture = Mixture(MixtureConfig.from_file(config.mixture_path()), sampling,
                      skip_bad=config.data.skip_bad)
    check_dataset_tokens(model_config, mixture.names, config.mixture_path())
    # per rank: samples per micro-batch and micro-batches per optimizer step
    micro, accum = _micro_batching(config, runtime.world_size)

    # the model, EMA, optimizer and schedule: fresh, or where the checkpoint left them
    learner = Learner.create(config, model_config, runtime)
    step, position, changes = 0, 0, []
    # a killed save leaves a temporary folder, never a checkpoint; remove those first
    if runtime.is_main and (removed := clean_stale_temp_dirs(ckpt_root)):
        log.info("removed %d unfinished checkpoint folder(s) of a killed run in %s",
                 removed, ckpt_root)
    if resume:
        step, position, changes = resume_from(ckpt_root, learner.model, learner.ema,
                                              learner.optimizer, learner.scheduler, config,
                                              model_config, allow_config_change)
        if runtime.is_main:
            log.info("resumed from %s at step %d", ckpt_root / "last", step)
    learner.wrap(config, runtime)  # after the resume: DDP and compile see the loaded weights

    # the data stream, from the sampler position the run has reached
    cached = prepare_frame_cache(mixture, config, runtime, progress=progress)
    workers = config.data.num_workers
    if workers == "auto":  # from the cache a sample is a few copies: no worker processes
        workers = 0 if cached else 2
    if runtime.is_main:
        log.info("data: %s, %d loader worker(s) per rank",
                 "frame cache" if cached else "decoding frames from the files", workers)
    loader, _ = make_loader(mixture, micro, seed=config.seed, rank=runtime.rank,
                            world_size=runtime.world_size, start=position, num_workers=workers,
                            prefetch_factor=config.data.prefetch_factor,
                            pin_memory=runtime.device.type == "cuda",
                            noise=NoiseDraws(model_config.noise_draws,
                                             model_config.diffusion_iters))
    batches = iter(loader)
    logger = Logger(out, runtime, config)
    save = _checkpoint_writer(ckpt_root, learner, mixture, config, model_config, changes, runtime)

    bar = None
    if progress and runtime.is_main:

        bar = tqdm(total=config.steps, initial=step, desc="train", unit="step", dynamic_ncols=True)
    metrics: dict[str, float] = {}
    last_path = None
    window = _Window()
    learner.model.train()
    # stop_after ends this invocation early; the LR schedule still runs to config.steps
    stop_at = config.steps if stop_after is None else min(config.steps, step + stop_after)
    while step < stop_at:
        # 1. this step's micro-batches, the wait for them timed
        t0 = time.perf_counter()
        with torch.profiler.record_function("train.wait_for_data"):
            micro_batches = [next(batches) for _ in range(accum)]
        window.wait += time.perf_counter() - t0
        # 2. one optimizer step
        result = optimizer_step(learner, micro_batches, step, config, model_config, runtime)
        step += 1
        position += accum * micro
        window.samples += accum * micro * runtime.world_size
        # 3. progress, logs, validation and checkpoints, each on its schedule
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{result.loss:.4f}")
        if step % config.log_every == 0 or step == config.steps:
            metrics = {**_train_metrics(result, model_config), **window.rates()}
            logger.log(metrics, step)
            window = _Window()
        if config.val_every and step % config.val_every == 0 or step == config.steps:
            # the EMA weights on held-out episodes, on rank 0; the other ranks wait
            if runtime.is_main and any(ix.entries["val"] for ix in mixture.indexes):
                val = {f"val/{k}": v for k, v in
                       validate(learner.ema.module, mixture, config, runtime, micro).items()}
                logger.log(val, step)
                metrics.update(val)
            if runtime.world_size > 1:
                dist.barrier()
        # also at the end and where stop_after stops, so that resume=True can continue
        if config.ckpt_every and step % config.ckpt_every == 0 or step in (config.steps, stop_at):
            last_path = save(step, position)
    if bar is not None:
        bar.close()
    logger.close()
    if runtime.world_size > 1:
        dist.barrier()
    return {"step": step, "metrics": metrics, "checkpoint": str(last_path) if last_path else None}


def _micro_batching(config: TrainConfig, world: int) -> tuple[int, int]:
    """``(micro-batch size, micro-batches per step)`` of each rank; ConfigError when
    ``batch_size`` is not a multiple of the micro-batch size x ranks."""
    micro = config.micro_batch_size or config.batch_size // world
    if micro < 1 or config.batch_size % (micro * world):
        raise ConfigError(f"batch_size: {config.batch_size} is not a multiple of micro_batch_size "
                          f"({micro}) x ranks ({world})")
    return micro, config.batch_size // (micro * world)


def _train_metrics(result: StepMetrics, model_config: ModelConfig) -> dict[str, float]:
    """The ``train/...`` figures of one step, as TensorBoard shows them."""
    metrics = {"train/loss": result.loss, f"train/{model_config.head}_loss": result.action_loss,
               "train/distance_loss": result.distance_loss, "train/lr": result.lr,
               "train/grad_norm": result.grad_norm}
    if model_config.embedding_distance_head:
        metrics["train/embedding_distance_loss"] = result.embedding_distance_loss
    return metrics


class _Window:
    """Throughput since the last log: samples trained and seconds spent waiting for data."""

    def __init__(self):
        self.t0, self.wait, self.samples = time.perf_counter(), 0.0, 0

    def rates(self) -> dict[str, float]:
        elapsed = max(time.perf_counter() - self.t0, 1e-9)
        return {"perf/samples_per_s": self.samples / elapsed,
                "perf/data_wait_fraction": self.wait / elapsed}


def _checkpoint_writer(root: Path, learner: Learner, mixture: Mixture, config: TrainConfig,
                       model_config: ModelConfig, changes: list, runtime: Runtime
                       ) -> Callable[[int, int], Path | None]:
    """``save(step, position)``: rank 0 writes a checkpoint (weights, EMA, configs,
    normalization, train state) and returns its path; every rank waits for it."""
    normalization = {"datasets": mixture.names, **mixture.normalization(),
                     "sampling": to_dict(mixture.sampling)}
    saved_config = {"train": to_dict(config), "model": to_dict(model_config),
                    "preset": config.preset}
    if changes:
        saved_config["resumed_with_changes"] = changes

    def save(at_step: int, at_position: int) -> Path | None:
        path = None
        if runtime.is_main:
            path = ckpt.save_checkpoint(
                root, at_step, config=saved_config, model_state=learner.model.state_dict(),
                ema_state=learner.ema.module.state_dict(), normalization=normalization,
                train_state=train_state(learner.optimizer, learner.scheduler, at_step,
                                        at_position),
                keep=config.keep_checkpoints)
        if runtime.world_size > 1:
            dist.barrier()
        return path

    return save
