"""Mixture weights, domain balancing, held-out episodes and the resumable, sharded loader."""

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from xembody.config import ConfigError, from_dict
from xembody.data.formats.gnm import write_gnm_dataset
from xembody.data.loader import make_loader
from xembody.data.mixture import (
    Mixture,
    MixtureConfig,
    NoiseDraws,
    mixture_weights,
    sample_generator,
)
from xembody.data.registry import get_spec
from xembody.data.sampling import SamplingConfig

ROOT = Path(__file__).resolve().parents[2]
SAMPLING = SamplingConfig(context=2, chunk_size=4, goal_min=3, goal_max=6, image_size=(24, 24),
                          short_episodes="keep")


def config(datasets, **kw):
    return from_dict(MixtureConfig, {"datasets": datasets, "data_root": str(ROOT / "tests/fixtures"), **kw})


SMALL = [{"spec": "bridge", "path": "rlds/bridge/0.1.0", "weight": 3.0},
         {"spec": "viola", "path": "rlds/viola/0.1.0", "weight": 1.0},
         {"spec": "go_stanford", "path": "gnm/go_stanford"}]


@pytest.fixture(scope="module")
def mixture():
    return Mixture(config(SMALL, balance={"manipulation": 0.5, "navigation": 0.5}), SAMPLING)


def test_explicit_weights_are_normalized():
    specs = [get_spec(n) for n in ("bridge", "viola", "go_stanford")]
    cfg = config([dict(d, weight=w) for d, w in zip(SMALL, (3.0, 1.0, 4.0))])
    np.testing.assert_allclose(mixture_weights(cfg, specs, [3, 3, 2]), [3 / 8, 1 / 8, 4 / 8])


def test_domain_balance_navigation_by_trajectories():
    specs = [get_spec(n) for n in ("bridge", "viola", "go_stanford", "recon", "bdd100k")]
    cfg = config([{"spec": "bridge", "weight": 3.0}, {"spec": "viola", "weight": 1.0},
                  {"spec": "go_stanford"}, {"spec": "recon"}, {"spec": "bdd100k"}],
                 balance={"manipulation": 0.5, "navigation": 0.5})
    w = mixture_weights(cfg, specs, [10, 10, 100, 300, 100])
    np.testing.assert_allclose(w, [0.375, 0.125, 0.1, 0.3, 0.1])  # driving counts as navigation


def test_bad_mixture_configs_name_the_field():
    with pytest.raises(ConfigError, match="'bridge' has no weight and no `balance`"):
        config([{"spec": "bridge"}])
    with pytest.raises(ConfigError, match="balance.driving: unknown domain group"):
        config(SMALL, balance={"manipulation": 0.5, "driving": 0.5})
    with pytest.raises(ConfigError, match=r"datasets\[0\].weight: must be >= 0"):
        config([{"spec": "bridge", "weight": -1.0}])
    with pytest.raises(ConfigError, match="unknown dataset 'bridgee'"):
        Mixture(config([{"spec": "bridgee", "weight": 1.0}]), SAMPLING)
    specs = [get_spec("bridge")]
    with pytest.raises(ConfigError, match="balance.navigation: no navigation dataset"):
        mixture_weights(config([{"spec": "bridge", "weight": 1.0}],
                               balance={"manipulation": 0.5, "navigation": 0.5}), specs, [3])


def test_paper_mixture_configs_resolve_every_spec():
    for name in ("paper", "paper_balanced"):
        cfg = MixtureConfig.from_file(ROOT / f"configs/mixtures/{name}.yaml")
        specs = [cfg.resolve(e)[0] for e in cfg.datasets]
        assert len(specs) == 18
        groups = Counter(s.domain for s in specs)
        assert groups == {"manipulation": 10, "navigation": 7, "driving": 1}
    table = MixtureConfig.from_file(ROOT / "configs/mixtures/paper.yaml")
    w = mixture_weights(table, specs, [1] * 18)
    nav = sum(wi for wi, s in zip(w, specs) if s.domain != "manipulation")
    assert nav == pytest.approx(56.3 / 99.9, abs=1e-3)  # GNM 46.3% + BDD100k 10% of the table


def test_drawn_shares_follow_the_weights(mixture):
    np.testing.assert_allclose(mixture.weights, [0.375, 0.125, 0.5])
    drawn = Counter(int(mixture.sample(i, seed=1)["dataset_id"]) for i in range(1200))
    for d, w in enumerate(mixture.weights):
        assert abs(drawn[d] / 1200 - w) < 0.05
    # domain ids follow the spec's domain
    s = mixture.sample(0, seed=0)
    assert int(s["domain_id"]) == ["manipulation", "navigation", "driving"].index(
        mixture.indexes[int(s["dataset_id"])].spec.domain)


def test_a_sample_draws_from_numpy_default_rng_of_its_seed_and_position(mixture):
    # the stream's contract, kept by the faster generator and dataset draw: sample i of seed s
    # is default_rng([s, i, split, attempt]) and its first draw is Generator.choice(p=weights)
    for split, code in (("train", 0), ("val", 1)):
        weights = mixture.split_weights(split)
        for i in range(200):
            reference = np.random.default_rng([5, i, code, 0]).choice(len(weights), p=weights)
            assert int(mixture.sample(i, seed=5, split=split)["dataset_id"]) == reference
    for words in ((0, 0, 0, 0), (7, 2**32 - 1, 1, 3), (2**40 + 5, 3, 0, 0), (1, 2**63, 0, 1)):
        np.testing.assert_array_equal(sample_generator(*words).integers(1 << 62, size=6),
                                      np.random.default_rng(list(words)).integers(1 << 62, size=6))
    with pytest.raises(ValueError):
        sample_generator(-1, 0)


def test_validation_episodes_never_overlap_training(mixture):
    for index in mixture.indexes:
        train = {e.ref.episode_id for e in index.entries["train"]}
        val = {e.ref.episode_id for e in index.entries["val"]}
        assert not train & val
    viola = mixture.indexes[1]
    assert [e.ref.split for e in viola.entries["val"]] == ["test"]  # its own held-out split
    assert {e.ref.split for e in viola.entries["train"]} == {"train"}
    # go_stanford: the GNM test split is held out
    gnm = mixture.indexes[2]
    assert [e.ref.episode_id for e in gnm.entries["val"]] == ["gs_hall_2019-04-24-14-15-37_0"]
    v = mixture.sample(3, seed=0, split="val")
    index = mixture.indexes[int(v["dataset_id"])]
    assert index.entries["val"], "val samples come from datasets with held-out episodes"


def _batches(loader, n):
    out = []
    for i, b in enumerate(loader):
        out.append(b)
        if i + 1 == n:
            break
    return out


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_loader_is_deterministic_for_any_worker_count_and_resumes(mixture):
    loader0, _ = make_loader(mixture, 6, seed=5, num_workers=0)
    reference = _batches(loader0, 4)
    loader2, _ = make_loader(mixture, 6, seed=5, num_workers=2)
    for a, b in zip(reference, _batches(loader2, 4)):
        _same(a, b)
    assert reference[0]["obs"].shape == (6, 3, 24, 24, 3) and reference[0]["obs"].dtype == torch.uint8
    assert reference[0]["actions"].shape == (6, 4, 7) and reference[0]["action_pad"].dtype == torch.bool
    # resume after 2 batches: the sampler position gives the same 3rd and 4th batch
    _, sampler = make_loader(mixture, 6, seed=5)
    state = sampler.state_dict(consumed=12)
    resumed, _ = make_loader(mixture, 6, seed=5, start=state["position"])
    for a, b in zip(reference[2:], _batches(resumed, 2)):
        _same(a, b)
    other_seed, _ = make_loader(mixture, 6, seed=6)
    assert not torch.equal(_batches(other_seed, 1)[0]["obs"], reference[0]["obs"])


def test_ranks_shard_the_global_stream(mixture):
    single, _ = make_loader(mixture, 4, seed=2)
    whole = _batches(single, 2)
    r0, _ = make_loader(mixture, 2, seed=2, rank=0, world_size=2)
    r1, _ = make_loader(mixture, 2, seed=2, rank=1, world_size=2)
    b0, b1 = _batches(r0, 4), _batches(r1, 4)
    # global sample g goes to rank g % 2: the ranks' first batches interleave the stream
    stream = torch.cat([whole[0]["obs"], whole[1]["obs"]])
    np.testing.assert_array_equal(torch.cat([b0[0]["obs"], b0[1]["obs"]]), stream[0::2])
    np.testing.assert_array_equal(torch.cat([b1[0]["obs"], b1[1]["obs"]]), stream[1::2])


def test_each_sample_draws_its_own_diffusion_noise_and_dropout_key(mixture):
    draws = NoiseDraws(draws=3, iters=50)
    plain = _batches(make_loader(mixture, 4, seed=2)[0], 2)
    noisy = _batches(make_loader(mixture, 4, seed=2, noise=draws)[0], 2)
    for a, b in zip(plain, noisy):  # the sample itself is the one drawn without noise
        assert set(b) - set(a) == {"noise", "timesteps", "dropout_seed"}
        _same(a, {k: v for k, v in b.items() if k in a})
        assert b["noise"].shape == (4, 3, 4, 7) and b["noise"].dtype == torch.float32
        assert b["timesteps"].shape == (4, 3) and b["timesteps"].dtype == torch.int64
        assert int(b["timesteps"].min()) >= 0 and int(b["timesteps"].max()) < 50
        seeds = b["dropout_seed"]
        assert seeds.shape == (4,) and seeds.dtype == torch.int64 and len(set(seeds.tolist())) == 4
        assert int(seeds.min()) >= 0 and int(seeds.max()) < 1 << 32
    every = torch.cat([b["noise"] for b in noisy])
    assert abs(float(every.mean())) < 0.15 and 0.85 < float(every.std()) < 1.15
    assert not torch.equal(every[0], every[1])  # each sample its own draw
    # a sample's noise depends on the sample alone: not on the rank, nor on the batching
    r1 = _batches(make_loader(mixture, 2, seed=2, rank=1, world_size=2, noise=draws)[0], 1)[0]
    assert torch.equal(r1["noise"], noisy[0]["noise"][1::2])
    assert torch.equal(r1["timesteps"], noisy[0]["timesteps"][1::2])
    assert torch.equal(r1["dropout_seed"], noisy[0]["dropout_seed"][1::2])
    with pytest.raises(ConfigError, match="need draws >= 1"):
        NoiseDraws(draws=0, iters=50)


def test_unreadable_frame_is_an_error_or_a_counted_skip(tmp_path):
    from xembody.data.episode import DataError
    from xembody.data.formats.gnm import write_gnm_dataset

    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (12, 24, 32, 3), dtype=np.uint8)
    yaw = np.zeros(12)
    pos = np.stack([np.arange(12) * 0.12, np.zeros(12)], -1)
    write_gnm_dataset(tmp_path, "go_stanford", {"a": (pos, yaw, frames)}, {"train": ["a"]})
    (tmp_path / "go_stanford/a/5.jpg").write_bytes(b"not a jpeg")
    cfg = from_dict(MixtureConfig, {"datasets": [{"spec": "go_stanford", "weight": 1.0}],
                                    "data_root": str(tmp_path)})
    strict = Mixture(cfg, SAMPLING, use_cache=False)
    with pytest.raises(DataError, match=r"go_stanford/a/5.jpg.*cannot decode image"):
        for i in range(200):
            strict.sample(i, seed=0)
    lenient = Mixture(cfg, SAMPLING, skip_bad=True, use_cache=False)
    samples = [lenient.sample(i, seed=0) for i in range(60)]
    assert len(samples) == 60 and lenient.sample_skips
    assert all("5.jpg" in s for s in lenient.sample_skips)
    # deterministic: the same redraws happen again
    again = Mixture(cfg, SAMPLING, skip_bad=True, use_cache=False)
    for i in range(60):
        np.testing.assert_array_equal(again.sample(i, seed=0)["obs"], samples[i]["obs"])


def test_one_spec_twice_needs_distinct_names():
    twice = [{"spec": "viola", "path": "rlds/viola/0.1.0", "weight": 1.0},
             {"spec": "viola", "path": "rlds/viola/0.1.0", "weight": 1.0}]
    with pytest.raises(ConfigError, match="a dataset name appears twice"):
        Mixture(config(twice), SAMPLING)
    twice[1]["name"] = "viola_again"
    mixture = Mixture(config(twice), SAMPLING)
    assert mixture.names == ["viola", "viola_again"]
    assert set(mixture.normalization()) == {"viola", "viola_again"}
    assert mixture.indexes[1].stats.dataset == "viola_again"


def test_turn_weight_draws_turning_steps_more_often_in_training_only(tmp_path):
    # 20 steps straight east, then a left turn through 90 degrees over 10 steps, then north
    heading = np.concatenate([np.zeros(20), np.linspace(0, np.pi / 2, 10), np.full(20, np.pi / 2)])
    pos = np.cumsum(np.stack([np.cos(heading), np.sin(heading)], -1) * 0.12, axis=0)
    frames = np.zeros((len(heading), 24, 32, 3), dtype=np.uint8)
    runs = {name: (pos, heading, frames) for name in ("a", "b")}
    write_gnm_dataset(tmp_path, "go_stanford", runs, {"train": ["a"], "test": ["b"]})
    cfg = from_dict(MixtureConfig, {"datasets": [{"spec": "go_stanford", "weight": 1.0}],
                                    "data_root": str(tmp_path)})
    uniform = Mixture(cfg, SAMPLING, use_cache=False)
    weighted = uniform.with_sampling(navigation_turn_weight=4.0)
    turning = {t for t in range(len(heading) - 1)
               if abs(uniform.indexes[0].entries["train"][0].actions.chunk_sideways(4)[t]) > 0.5}
    assert 8 <= len(turning) <= 20

    def turning_share(mixture, split):
        return np.mean([int(mixture.sample(i, seed=1, split=split)["t"]) in turning
                        for i in range(400)])

    base, more = turning_share(uniform, "train"), turning_share(weighted, "train")
    assert abs(base - len(turning) / (len(heading) - 1)) < 0.08
    assert more > base + 0.2
    assert turning_share(weighted, "val") == turning_share(uniform, "val")
    # the option off leaves the stream untouched
    again = uniform.with_sampling(navigation_turn_weight=0.0)
    for i in range(20):
        assert int(again.sample(i, seed=1)["t"]) == int(uniform.sample(i, seed=1)["t"])
    with pytest.raises(ConfigError, match="navigation_turn_weight"):
        uniform.with_sampling(navigation_turn_weight=-1.0)
