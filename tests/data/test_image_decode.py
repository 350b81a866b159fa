"""The frame decoder: libjpeg-turbo (simplejpeg) for JPEGs must give PIL's pixels exactly, on
files other libraries wrote and on the JPEG variants cameras and writers produce; damaged and
non-JPEG bytes keep PIL's behaviour and a DataError that names the frame."""

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from xembody.data.episode import DataError, decode_image_bytes
from xembody.data.formats.rlds import RldsReader

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def _pil(data: bytes) -> np.ndarray:
    with Image.open(io.BytesIO(data)) as img:
        return np.asarray(img.convert("RGB"))


def _scene(h: int = 72, w: int = 96, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    base = np.stack([np.sin(xx / 7) * 80 + 120, np.cos(yy / 5) * 60 + 100, (xx + yy) % 256], -1)
    return (base + rng.normal(0, 12, (h, w, 3))).clip(0, 255).astype(np.uint8)


def _jpeg(image: np.ndarray, mode: str = "RGB", **save) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(image).convert(mode).save(buf, format="JPEG", **save)
    return buf.getvalue()


def test_jpegs_written_by_tfds_and_gnm_decode_to_pils_pixels():
    gnm = sorted((FIXTURES / "gnm").rglob("*.jpg"))
    assert gnm, "the GNM fixture has JPEG frames"
    for path in gnm:
        data = path.read_bytes()
        np.testing.assert_array_equal(decode_image_bytes(data, str(path)), _pil(data))
    # TFDS's encoder (TensorFlow's libjpeg) wrote the RLDS fixture's frames
    reader = RldsReader(FIXTURES / "rlds/bridge/0.1.0")
    ref = reader.splits()["train"][0]
    episode = reader.read(ref)
    camera = next(iter(episode.images))
    frames = reader.read_camera(ref, camera)
    for t in range(len(frames)):
        data = frames.encoded(t)
        assert data[:2] == b"\xff\xd8"
        decoded = decode_image_bytes(data, f"frame {t}")
        assert decoded.dtype == np.uint8 and decoded.ndim == 3 and decoded.shape[-1] == 3
        np.testing.assert_array_equal(decoded, _pil(data))


@pytest.mark.parametrize("variant", [
    {"quality": 95}, {"quality": 40}, {"quality": 90, "subsampling": 0},
    {"quality": 90, "subsampling": 1}, {"quality": 90, "subsampling": 2},
    {"quality": 85, "progressive": True}, {"quality": 90, "optimize": True},
])
def test_jpeg_variants_decode_to_pils_pixels(variant):
    data = _jpeg(_scene(), **variant)
    decoded = decode_image_bytes(data, "frame")
    assert decoded.shape == (72, 96, 3)
    np.testing.assert_array_equal(decoded, _pil(data))


def test_a_grey_jpeg_becomes_three_equal_channels_like_pil():
    data = _jpeg(_scene(), mode="L", quality=90)
    decoded = decode_image_bytes(data, "grey frame")
    assert decoded.shape == (72, 96, 3)
    np.testing.assert_array_equal(decoded[..., 0], decoded[..., 2])
    np.testing.assert_array_equal(decoded, _pil(data))


def test_a_cmyk_jpeg_still_decodes_through_pil():
    data = _jpeg(_scene(), mode="CMYK", quality=90)
    np.testing.assert_array_equal(decode_image_bytes(data, "cmyk frame"), _pil(data))


def test_damaged_jpegs_are_refused_with_the_frames_name():
    data = _jpeg(_scene(), quality=90)
    with pytest.raises(DataError, match="shard-2 episode 5 frame 3: cannot decode image"):
        decode_image_bytes(data[: len(data) // 2], "shard-2 episode 5 frame 3")
    with pytest.raises(DataError, match="cannot decode image"):
        decode_image_bytes(b"\xff\xd8" + b"\x00" * 200, "frame")
    with pytest.raises(DataError, match="cannot decode image"):
        decode_image_bytes(b"not an image", "frame")


def test_pngs_decode_as_before():
    image = _scene()
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    np.testing.assert_array_equal(decode_image_bytes(buf.getvalue(), "png"), image)
