"""The diffusion action head: a conditional 1-D U-Net trained and sampled with DDPM.

Noise schedule and sampling steps come from ``diffusers.DDPMScheduler`` (squaredcos_cap_v2,
predicted sample clipped to [-1, 1]), with as many inference steps as training steps (10 in
every preset). The denoiser predicts the noise (``epsilon``, Diffusion Policy's and NoMaD's
choice) or the clean chunk itself (``sample``); see :class:`DiffusionHead`.

Sampling runs the scheduler's arithmetic itself: :class:`DDPMStep` reads every coefficient
of ``DDPMScheduler.step`` from the scheduler once and applies the same float32 operations in
the same order, drawing the same noise from the generator at the same point, so it returns
what ``scheduler.step`` returns (bit for bit on CPU, tested) without its per-call Python cost.
The denoiser calls go through :func:`~xembody.models.unet_workspace.workspace` without
autograd, else :class:`~xembody.models.unet_inference.UnetPlan`. ``sample(...,
impl="reference")`` keeps the original loop
(``unet.forward`` + ``scheduler.step``) for tests and benchmarks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from diffusers import DDPMScheduler
from torch import nn

from xembody.models.unet import ConditionalUnet1D
from xembody.models.unet_inference import UnetPlan
from xembody.models.unet_workspace import workspace, workspace_applies


@dataclass(frozen=True)
class DDPMStep:
    """One ``DDPMScheduler.step`` (epsilon or sample prediction, clipped, fixed_small variance)
    with its coefficients precomputed as Python floats (each the float32 value diffusers
    computes).

    ``x_prev = c_orig * clip(x0) + c_sample * x + sigma * noise`` with noise drawn only when
    ``timestep > 0``, as in diffusers; ``x0`` is the denoiser's output itself when
    ``predicts_sample``, else ``(x - sqrt_beta * eps) / sqrt_alpha``.
    """

    timestep: int
    sqrt_beta_prod: float
    sqrt_alpha_prod: float
    c_orig: float
    c_sample: float
    sigma: float
    clip: float | None
    predicts_sample: bool = False

    @classmethod
    def from_scheduler(cls, scheduler: DDPMScheduler, t: torch.Tensor) -> DDPMStep:
        """The coefficients ``scheduler.step`` uses at step ``t``, by its own float32 ops."""
        c = scheduler.config
        if (c.prediction_type not in ("epsilon", "sample") or c.thresholding
                or c.variance_type not in ("fixed_small", None)):
            raise NotImplementedError(f"DDPMStep: unsupported scheduler config {dict(c)}")
        prev_t = scheduler.previous_timestep(t)
        alpha_prod_t = scheduler.alphas_cumprod[t]
        alpha_prod_t_prev = scheduler.alphas_cumprod[prev_t] if prev_t >= 0 else scheduler.one
        beta_prod_t = 1 - alpha_prod_t
        beta_prod_t_prev = 1 - alpha_prod_t_prev
        current_alpha_t = alpha_prod_t / alpha_prod_t_prev
        current_beta_t = 1 - current_alpha_t
        sigma = scheduler._get_variance(t) ** 0.5 if t > 0 else torch.tensor(0.0)
        return cls(
            timestep=int(t),
            sqrt_beta_prod=float(beta_prod_t ** 0.5),
            sqrt_alpha_prod=float(alpha_prod_t ** 0.5),
            c_orig=float((alpha_prod_t_prev ** 0.5 * current_beta_t) / beta_prod_t),
            c_sample=float(current_alpha_t ** 0.5 * beta_prod_t_prev / beta_prod_t),
            sigma=float(sigma),
            clip=float(c.clip_sample_range) if c.clip_sample else None,
            predicts_sample=c.prediction_type == "sample",
        )

    def __call__(self, output: torch.Tensor, sample: torch.Tensor,
                 generator: torch.Generator | None = None) -> torch.Tensor:
        """x_{t-1} float [N, K, A] from the denoiser's output and x_t (both [N, K, A])."""
        if self.predicts_sample:
            pred = output
        else:
            pred = (sample - self.sqrt_beta_prod * output) / self.sqrt_alpha_prod
        if self.clip is not None:
            pred = pred.clamp(-self.clip, self.clip)
        prev = self.c_orig * pred + self.c_sample * sample
        if self.timestep > 0:
            # diffusers' randn_tensor: drawn on the generator's device, then moved.
            device = generator.device if generator is not None else sample.device
            noise = torch.randn(sample.shape, generator=generator, device=device,
                                dtype=sample.dtype).to(sample.device)
            prev = prev + self.sigma * noise
        return prev


class DiffusionHead(nn.Module):
    """Denoising-diffusion action head over a [K, A] chunk, conditioned on z [B, D].

    ``prediction``: what the denoiser outputs and the loss compares, ``epsilon`` (the noise)
    or ``sample`` (the clean chunk). With few diffusion steps most training draws are so noisy
    that a noise-predicting loss barely depends on the chunk, so its small entries (a
    navigation waypoint's sideways part) are learnt slowly; a sample-predicting loss weighs
    the chunk's error at every step (docs/model.md measures both).
    """

    def __init__(self, dim: int, chunk: int, action_dim: int, unet_dims: tuple[int, ...],
                 kernel: int, groups: int, step_dim: int, film_scale: bool, iters: int,
                 noise_draws: int = 1, prediction: Literal["epsilon", "sample"] = "epsilon"):
        super().__init__()
        if prediction not in ("epsilon", "sample"):
            raise ValueError(f"prediction: expected 'epsilon' or 'sample', got {prediction!r}")
        self.prediction = prediction
        self.chunk, self.action_dim, self.noise_draws = chunk, action_dim, noise_draws
        self.unet = ConditionalUnet1D(action_dim, dim, unet_dims, kernel, groups, step_dim,
                                      film_scale)
        # The schedule's tables live on the CPU even when the model is built under a device
        # context (e.g. meta for parameter counting); diffusers moves them as needed.
        with torch.device("cpu"):
            self.scheduler = DDPMScheduler(num_train_timesteps=iters,
                                           beta_schedule="squaredcos_cap_v2", clip_sample=True,
                                           prediction_type=prediction)
            self.scheduler.set_timesteps(iters)
            self.ddpm_steps = [DDPMStep.from_scheduler(self.scheduler, t)
                               for t in self.scheduler.timesteps]
        self.timestep_ints = tuple(step.timestep for step in self.ddpm_steps)

    def loss(self, z: torch.Tensor, actions: torch.Tensor, noise: torch.Tensor | None = None,
             steps: torch.Tensor | None = None,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """Squared error of the denoiser's output (the noise, or the clean chunk when
        ``prediction`` is ``sample``) per action entry, float [B, K, A].

        actions float [B, K, A] in [-1, 1]. Each sample gets ``noise_draws`` = n (noise, step)
        draws, all conditioned on the same z, and the error is averaged over them. ``noise``
        (float [B, K, A] when n = 1, else [B, n, K, A]) and ``steps`` (int [B] or [B, n]) may be
        given, e.g. drawn per sample for reproducibility; otherwise they are drawn from
        ``generator`` (on z's device) or the global RNG.
        """
        b, k, a = actions.shape
        n = self.noise_draws
        if noise is None:
            noise = torch.randn((b, n, k, a), generator=generator, device=actions.device,
                                dtype=actions.dtype)
        elif n == 1 and noise.dim() == 3:
            noise = noise.unsqueeze(1)
        if steps is None:
            steps = torch.randint(0, self.scheduler.config.num_train_timesteps, (b, n),
                                  generator=generator, device=actions.device)
        elif n == 1 and steps.dim() == 1:
            steps = steps.unsqueeze(1)
        if tuple(noise.shape) != (b, n, k, a):
            raise ValueError(f"noise: expected float [{b}, {n}, {k}, {a}] (noise_draws={n}; "
                             f"[{b}, {k}, {a}] when 1), got {list(noise.shape)}")
        if tuple(steps.shape) != (b, n):
            raise ValueError(f"timesteps: expected int [{b}, {n}] (noise_draws={n}; [{b}] when "
                             f"1), got {list(steps.shape)}")
        noise, steps = noise.reshape(b * n, k, a), steps.reshape(b * n)
        cond = self.unet.condition(z).repeat_interleave(n)
        clean = actions.repeat_interleave(n, dim=0)
        noisy = self.scheduler.add_noise(clean, noise, steps)
        target = clean if self.prediction == "sample" else noise
        err = (self.unet(noisy, steps, cond) - target) ** 2
        return err.view(b, n, k, a).mean(dim=1)

    def sample(self, z: torch.Tensor, num_samples: int,
               generator: torch.Generator | None = None,
               impl: Literal["fast", "unet-plan", "reference"] = "fast") -> torch.Tensor:
        """Run the full DDPM chain: z float [B, D] -> actions float [B, S, K, A] in [-1, 1].

        The S samples of each z run as one batch of B*S rows; the noise is drawn from
        ``generator`` in the same order by every ``impl`` (the initial [B*S, K, A], then one
        draw per step t > 0), so all three return the same actions within float rounding:

        - ``fast``: :class:`DDPMStep` with :func:`~xembody.models.unet_workspace.workspace`
          (preallocated buffers, in-place layers) when autograd and autocast are off, else
          with :class:`~xembody.models.unet_inference.UnetPlan` (FiLM of all steps at once,
          GEMM convs);
        - ``unet-plan``: the plan with ``scheduler.step`` (an ablation);
        - ``reference``: ``unet.forward`` with the conditioning computed once, and
          ``scheduler.step``: the original loop.
        """
        if impl not in ("fast", "unet-plan", "reference"):
            raise ValueError(f"impl: expected 'fast', 'unet-plan' or 'reference', got {impl!r}")
        b = z.shape[0]
        x = torch.randn((b * num_samples, self.chunk, self.action_dim), generator=generator,
                        device=z.device, dtype=z.dtype)
        timesteps = self.scheduler.timesteps
        if impl == "fast" and workspace_applies(z):
            with workspace(self.unet, z, num_samples, self.timestep_ints, self.chunk) as denoise:
                for i, step in enumerate(self.ddpm_steps):
                    x = step(denoise(x, i), x, generator)
            return x.view(b, num_samples, self.chunk, self.action_dim)
        cond = self.unet.condition(z).repeat_interleave(num_samples)
        if impl == "reference":
            for t in timesteps:
                eps = self.unet(x, t, cond)
                x = self.scheduler.step(eps, t, x, generator=generator).prev_sample
        else:
            plan = UnetPlan(self.unet, cond, timesteps)
            for i, (t, step) in enumerate(zip(timesteps, self.ddpm_steps)):
                eps = plan(x, i)
                if impl == "fast":
                    x = step(eps, x, generator)
                else:
                    x = self.scheduler.step(eps, t, x, generator=generator).prev_sample
        return x.view(b, num_samples, self.chunk, self.action_dim)
