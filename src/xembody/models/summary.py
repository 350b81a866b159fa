"""Parameter counts and FLOPs of a model configuration (``xembody model summary``).

Models are built on the ``meta`` device: shapes only, no memory and no arithmetic, so even the
186M preset is summarized in about a second. FLOPs are counted by
``torch.utils.flop_counter.FlopCounterMode`` (matrix multiplications and convolutions, 2 per
multiply-add; elementwise work such as norms and activations is not counted).
"""

from __future__ import annotations

import torch
from torch.utils.flop_counter import FlopCounterMode

from xembody.config import to_dict
from xembody.data.alignment import ACTION_DIM
from xembody.models.config import ModelConfig
from xembody.models.diffusion import DiffusionHead
from xembody.models.policy_model import PolicyModel


def count_parameters(module: torch.nn.Module | None) -> int:
    """Number of trainable parameters (0 for None)."""
    if module is None:
        return 0
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def parameter_counts(model: PolicyModel) -> dict[str, int]:
    """Trainable parameters per component (``obs_encoder``, ``goal_encoder``,
    ``transformer``, ``action_head``, ``distance_head``) and ``total``."""
    counts = {name: count_parameters(m) for name, m in model.components().items()}
    counts["total"] = count_parameters(model)
    return counts


def _flops(fn) -> int:
    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def flops_per_sample(model: PolicyModel) -> dict[str, int]:
    """FLOPs for one sample (batch of 1) on the model's device.

    ``encode``: encoders + transformer; ``action_head_call``: one denoiser call (diffusion;
    with the FiLM conditioning) or one logits call (discrete); ``forward``: encode + one head
    call + distance head (a training forward); ``sample``: encode + a full sampling chain
    (``diffusion_iters`` denoiser calls, conditioning computed once) + distance head.
    """
    c = model.config
    device = next(model.parameters()).device
    s = c.image_size
    obs = torch.zeros(1, c.num_frames, s, s, 3, dtype=torch.uint8, device=device)
    goal = torch.zeros(1, s, s, 3, dtype=torch.uint8, device=device)
    mask = torch.zeros(1, dtype=torch.bool, device=device)
    ids = torch.zeros(1, dtype=torch.long, device=device)
    head = model.action_head
    with torch.no_grad():
        z, pair_token = model.encode_parts(obs, goal, mask, dataset_id=ids)
        if isinstance(head, DiffusionHead):
            x = torch.zeros(1, c.chunk, ACTION_DIM, device=device)
            t = torch.zeros(1, dtype=torch.long, device=device)

            def head_call():
                return head.unet(x, t, z)
        else:
            def head_call():
                return head.logits(z)

        encode = _flops(lambda: model.encode(obs, goal, mask, dataset_id=ids))
        call = _flops(head_call)
        distance = _flops(lambda: model.predict_distance(z, pair_token))
        # The reference loop: the model's own arithmetic. (The fast sampler also multiplies
        # the zero taps of its polyphase transposed convs, a few percent more on paper.)
        sample = _flops(lambda: model.sample_actions(z, 1, impl="reference"))
    return {"encode": encode, "action_head_call": call, "forward": encode + call + distance,
            "sample": encode + sample + distance}


def summarize(config: ModelConfig, preset: str | None = None) -> dict:
    """Plain-data summary of ``config``: parameters per component, ``total_params``, FLOPs per
    sample (:func:`flops_per_sample`) and the configuration itself."""
    with torch.device("meta"):
        model = PolicyModel(config, load_encoder_weights=False)
    params = parameter_counts(model)
    return {
        "preset": preset,
        "params": params,
        "total_params": params["total"],
        "flops_per_sample": flops_per_sample(model),
        "config": to_dict(config),
    }


def _human(n: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(n) >= scale:
            return f"{n / scale:.2f}{unit}"
    return str(int(n))


def format_summary(summary: dict) -> str:
    """Human-readable table of a :func:`summarize` result."""
    c = summary["config"]
    name = summary["preset"] or "custom config"
    lines = [
        f"model {name}: {c['obs_encoder']} obs encoder, "
        f"{c['goal_encoder'] if c['goal_conditioned'] else 'no'} goal encoder, "
        f"{c['layers']}x{c['embed_dim']} transformer (ff {c['ff_dim']}, {c['heads']} heads), "
        f"{c['head']} head; {c['image_size']} px, {c['context'] + 1} frames, chunk {c['chunk']}",
        "",
        f"{'component':<16}{'parameters':>14}{'share':>9}",
    ]
    total = summary["total_params"]
    for key, n in summary["params"].items():
        if key != "total":
            lines.append(f"{key:<16}{n:>14,}{n / total:>9.1%}")
    lines.append(f"{'total':<16}{total:>14,}   ({_human(total)})")
    lines += ["", "FLOPs per sample"]
    for key, n in summary["flops_per_sample"].items():
        lines.append(f"  {key:<18}{_human(n):>10}")
    return "\n".join(lines)
