"""Frame checks read a frame's size cheaply and catch the frames that do not decode."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from uavterrain.ingest.frames import (
    FrameError,
    decode_frame,
    inspect_compressed,
    inspect_raw,
    jpeg_size,
)

IMAGE = np.dstack([np.full((37, 53), v, np.uint8) for v in (200, 100, 30)])  # RGB, odd sizes


def jpeg(quality: int = 95, progressive: bool = False) -> bytes:
    flags = [cv2.IMWRITE_JPEG_QUALITY, quality, cv2.IMWRITE_JPEG_PROGRESSIVE, int(progressive)]
    return cv2.imencode(".jpg", cv2.cvtColor(IMAGE, cv2.COLOR_RGB2BGR), flags)[1].tobytes()


@pytest.mark.parametrize("progressive", [False, True])
def test_jpeg_size_and_decoding(progressive: bool) -> None:
    data = jpeg(progressive=progressive)
    assert jpeg_size(data) == (53, 37)
    info = inspect_compressed(data, "jpeg")
    assert info.ok and (info.width, info.height) == (53, 37)
    rgb = decode_frame(SimpleNamespace(data=np.frombuffer(data, np.uint8), format="jpeg"),
                       "compressed")
    assert rgb.shape == (37, 53, 3) and np.abs(rgb.astype(int) - IMAGE).max() <= 3
    assert inspect_compressed(data + bytes(16), "jpeg").ok  # zero padding after EOI is harmless


@pytest.mark.parametrize(("data", "reason"), [
    (jpeg()[:300], "truncated"),
    (jpeg()[:-2], "truncated"),
    (b"\xff\xd8" + bytes(200) + b"\xff\xd9", "without a frame header"),
    (b"GIF89a" + bytes(20), "neither JPEG nor PNG"),
    (b"", "neither JPEG nor PNG"),
])
def test_bad_compressed_frames(data: bytes, reason: str) -> None:
    info = inspect_compressed(data, "jpeg")
    assert not info.ok and reason in info.reason
    with pytest.raises(FrameError, match=reason):
        decode_frame(SimpleNamespace(data=np.frombuffer(data, np.uint8), format="jpeg"),
                     "compressed")


def test_png_and_raw_frames() -> None:
    png = cv2.imencode(".png", cv2.cvtColor(IMAGE, cv2.COLOR_RGB2BGR))[1].tobytes()
    assert inspect_compressed(png, "png").ok
    assert np.array_equal(decode_frame(SimpleNamespace(data=png, format="png"), "compressed"),
                          IMAGE)
    bgr = cv2.cvtColor(IMAGE, cv2.COLOR_RGB2BGR)
    padded = np.zeros((37, 53 * 3 + 5), np.uint8)  # rows padded to a step > width * 3
    padded[:, :159] = bgr.reshape(37, -1)
    raw = SimpleNamespace(width=53, height=37, encoding="bgr8", step=164, data=padded.ravel())
    assert np.array_equal(decode_frame(raw, "raw"), IMAGE)
    mono = SimpleNamespace(width=53, height=37, encoding="mono8", step=53,
                           data=IMAGE[..., 0].ravel())
    assert np.array_equal(decode_frame(mono, "raw")[..., 2], IMAGE[..., 0])
    assert "data holds" in inspect_raw(53, 37, "rgb8", 159, 100).reason
    assert "unsupported encoding" in inspect_raw(53, 37, "bayer_rggb8", 53, 53 * 37).reason
    assert "inconsistent size" in inspect_raw(53, 37, "rgb8", 100, 53 * 37 * 3).reason
