"""A checkpoint that would serve NaN commands or was changed after it was written is refused
at load, naming the file and the tensor or statistic."""

import json
import struct

import pytest
import torch
from safetensors.torch import load_file, save_file

from xembody.deploy.policy import Policy
from xembody.testing import write_untrained_checkpoint
from xembody.train import checkpoint as ckpt


@pytest.fixture
def checkpoint(tmp_path):
    return write_untrained_checkpoint(tmp_path / "ckpt")


def _data_start(file) -> int:
    (header_len,) = struct.unpack("<Q", file.read_bytes()[:8])
    return 8 + header_len


def test_weights_round_trip_with_their_digest(checkpoint):
    state = ckpt.load_weights(checkpoint / ckpt.EMA_FILE)
    from safetensors import safe_open

    with safe_open(checkpoint / ckpt.EMA_FILE, framework="pt") as handle:
        saved = handle.metadata()[ckpt.CHECKSUM_KEY]
    assert saved == ckpt.weights_digest(state) and len(saved) == 64
    # the digest sees a one-ulp change of one weight
    name = sorted(state)[0]
    changed = dict(state)
    changed[name] = state[name].clone()
    changed[name].view(-1)[0] = torch.nextafter(changed[name].view(-1)[0], torch.tensor(1e9))
    assert ckpt.weights_digest(changed) != saved


def test_a_flipped_weight_byte_is_caught(checkpoint):
    file = checkpoint / ckpt.MODEL_FILE
    data = bytearray(file.read_bytes())
    at = _data_start(file) + 4 * 1000  # the low mantissa byte of a float32: stays finite
    data[at] ^= 0x01
    file.write_bytes(bytes(data))
    with pytest.raises(ckpt.CheckpointError, match="weights_sha256 mismatch") as err:
        ckpt.load_weights(file)
    assert str(file) in str(err.value)
    with pytest.raises(ckpt.CheckpointError, match="mismatch"):
        Policy.from_pretrained(checkpoint, weights="model")


def test_a_nan_tensor_is_refused_by_name(checkpoint):
    file = checkpoint / ckpt.EMA_FILE
    state = load_file(file)
    name = sorted(k for k in state if state[k].is_floating_point())[3]
    state[name].view(-1)[2] = float("nan")
    save_file(state, file)  # no digest: the finite check alone must catch it
    with pytest.raises(ckpt.CheckpointError, match=f"tensor '{name}' holds 1 non-finite"):
        Policy.from_pretrained(checkpoint)


def test_a_checkpoint_without_a_digest_still_loads(checkpoint):
    file = checkpoint / ckpt.EMA_FILE
    state = load_file(file)
    save_file(state, file, metadata={"format_version": "1"})
    loaded = ckpt.load_weights(file)
    assert all(torch.equal(loaded[k], state[k]) for k in state)


def test_a_nan_statistic_is_refused_by_dataset_and_key(checkpoint):
    file = checkpoint / ckpt.NORMALIZATION_FILE
    norm = json.loads(file.read_text())
    norm["bridge"]["stats"]["scale"][2] = float("nan")
    file.write_text(json.dumps(norm))  # json writes NaN, Python's reader accepts it
    with pytest.raises(ckpt.CheckpointError, match=r"bridge\.stats\.scale\[2\]: not a finite"):
        Policy.from_pretrained(checkpoint)


def test_a_listed_dataset_without_an_entry_is_named(checkpoint):
    file = checkpoint / ckpt.NORMALIZATION_FILE
    norm = json.loads(file.read_text())
    del norm["go_stanford"]
    file.write_text(json.dumps(norm))
    with pytest.raises(ckpt.CheckpointError, match="'go_stanford' is listed in 'datasets' but"):
        Policy.from_pretrained(checkpoint)


def test_predict_never_returns_a_non_finite_action(checkpoint):
    import numpy as np

    from xembody.deploy.policy import NonFiniteOutputError

    policy = Policy.from_pretrained(checkpoint)
    # what a load refuses can still happen in memory (an overflow, a bad fine-tune)
    with torch.no_grad():
        policy.model.distance_head.net[-1].bias.fill_(float("inf"))
    obs = np.zeros((1, policy.config.num_frames, 32, 32, 3), np.uint8)
    obs[..., 0] = 200
    with pytest.raises(NonFiniteOutputError, match="non-finite distance"):
        policy.predict(obs, obs[:, -1], dataset="go_stanford")


def test_a_disk_too_small_for_the_next_checkpoint_is_named_before_writing(checkpoint, monkeypatch):
    root = checkpoint.parent
    state = {"w": torch.zeros(1024, 1024)}  # 4 MiB, twice (weights and EMA), plus the optimizer's
    usage = ckpt.shutil.disk_usage(root)
    monkeypatch.setattr(ckpt.shutil, "disk_usage",
                        lambda path: usage._replace(free=20 * 2**20))  # 20 MiB free
    before = sorted(p.name for p in root.iterdir())
    with pytest.raises(ckpt.CheckpointError, match=r"20 MiB free on its disk, a checkpoint "
                                                   r"needs about 28 MiB"):
        ckpt.save_checkpoint(root, 5, config={}, model_state=state, ema_state=state,
                             normalization={}, train_state={"optim": {"exp_avg": [state["w"]]}})
    assert sorted(p.name for p in root.iterdir()) == before  # nothing half-written
    assert (root / "last").resolve() == checkpoint  # the last complete one stays
    # with room, the same checkpoint is written
    monkeypatch.setattr(ckpt.shutil, "disk_usage", lambda path: usage._replace(free=2**30))
    written = ckpt.save_checkpoint(root, 5, config={}, model_state=state, ema_state=state,
                                   normalization={}, train_state={"step": 5})
    assert (root / "last").resolve() == written
