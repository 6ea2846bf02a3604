"""Checking and decoding camera frames from ``sensor_msgs/CompressedImage`` and ``Image`` messages.

The ingest stage indexes frames without keeping their pixels: :func:`inspect_frame` reads a
frame's size and tells whether it decodes, cheaply (a JPEG is decoded at 1/8 scale, which still
runs libjpeg over every entropy-coded segment). :func:`decode_frame` gives later stages the pixels
as RGB uint8, the array convention of docs/design.md.

libjpeg recovers from bit errors inside the entropy-coded data, so a JPEG with flipped bits
decodes (with artefacts) and counts as decodable; a truncated one, one without its SOI/EOI
markers, or one whose header and pixels disagree does not.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import cv2
import numpy as np

from uavterrain.ingest.errors import IngestError

JPEG_SOI = b"\xff\xd8"
JPEG_EOI = b"\xff\xd9"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: JPEG start-of-frame markers (baseline, extended, progressive, lossless...), not DHT/JPG/DAC
_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
#: markers without a length field
_STANDALONE = frozenset({0x01, *range(0xD0, 0xD9)})
#: raw encodings -> (channels, OpenCV conversion to RGB or None)
RAW_ENCODINGS: dict[str, tuple[int, int | None]] = {
    "rgb8": (3, None), "bgr8": (3, cv2.COLOR_BGR2RGB), "rgba8": (4, cv2.COLOR_RGBA2RGB),
    "bgra8": (4, cv2.COLOR_BGRA2RGB), "mono8": (1, cv2.COLOR_GRAY2RGB),
    "8UC1": (1, cv2.COLOR_GRAY2RGB), "8UC3": (3, cv2.COLOR_BGR2RGB),
}


class FrameError(IngestError, ValueError):
    """A frame's bytes do not decode to the image its message describes."""


def as_uint8(data: Any) -> np.ndarray:
    """Bytes, a memoryview or an array as a flat uint8 array, without copying where possible."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=np.uint8)
    return np.ascontiguousarray(data, dtype=np.uint8).ravel()


class FrameInfo(NamedTuple):
    width: int       # px, 0 when unknown
    height: int      # px, 0 when unknown
    format: str      # CompressedImage.format or Image.encoding
    ok: bool         # decodable
    reason: str      # why not, "" when ok


def jpeg_size(data: bytes | memoryview | np.ndarray) -> tuple[int, int] | None:
    """(width, height) px from a JPEG's start-of-frame segment, or None when there is none.

    >>> jpeg = cv2.imencode(".jpg", np.zeros((30, 48, 3), np.uint8))[1]
    >>> jpeg_size(jpeg)
    (48, 30)
    """
    buf = memoryview(as_uint8(data))
    if bytes(buf[:2]) != JPEG_SOI:
        return None
    i, n = 2, len(buf)
    while i + 4 <= n:
        if buf[i] != 0xFF:
            return None
        marker = buf[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in _STANDALONE:
            i += 2
            continue
        length = (buf[i + 2] << 8) | buf[i + 3]
        if marker in _SOF_MARKERS:
            if i + 9 > n:
                return None
            height = (buf[i + 5] << 8) | buf[i + 6]
            width = (buf[i + 7] << 8) | buf[i + 8]
            return width, height
        if marker == 0xDA:  # start of scan before any frame header
            return None
        i += 2 + length
    return None


def _jpeg_ends(data: np.ndarray) -> bool:
    if len(data) >= 2 and data[-2] == 0xFF and data[-1] == 0xD9:
        return True
    # some encoders pad after EOI; trailing zero bytes are harmless
    nonzero = np.flatnonzero(data)
    end = int(nonzero[-1]) + 1 if len(nonzero) else 0
    return end >= 2 and data[end - 2] == 0xFF and data[end - 1] == 0xD9


def inspect_compressed(data: Any, fmt: str) -> FrameInfo:
    """Size and decodability of a ``CompressedImage`` payload (JPEG or PNG)."""
    buf = as_uint8(data)
    head = buf[:8].tobytes()
    if head.startswith(JPEG_SOI):
        size = jpeg_size(buf)
        if size is None:
            return FrameInfo(0, 0, fmt, False, "JPEG without a frame header")
        width, height = size
        if not _jpeg_ends(buf):
            return FrameInfo(width, height, fmt, False, "JPEG truncated (no EOI marker)")
        small = cv2.imdecode(buf, cv2.IMREAD_REDUCED_GRAYSCALE_8)
        expect = (math.ceil(height / 8), math.ceil(width / 8))
        if small is None or small.shape[:2] != expect:
            return FrameInfo(width, height, fmt, False, "JPEG does not decode")
        return FrameInfo(width, height, fmt, True, "")
    if head == PNG_SIGNATURE:
        image = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
        if image is None:
            return FrameInfo(0, 0, fmt, False, "PNG does not decode")
        return FrameInfo(image.shape[1], image.shape[0], fmt, True, "")
    return FrameInfo(0, 0, fmt, False, f"neither JPEG nor PNG data (starts {head[:4].hex()})")


def inspect_raw(width: int, height: int, encoding: str, step: int, size: int) -> FrameInfo:
    """Size and consistency of a raw ``Image`` (``size``: bytes in ``data``)."""
    if encoding not in RAW_ENCODINGS:
        return FrameInfo(width, height, encoding, False,
                         f"unsupported encoding {encoding!r}; known: {sorted(RAW_ENCODINGS)}")
    channels = RAW_ENCODINGS[encoding][0]
    if width <= 0 or height <= 0 or step < width * channels:
        return FrameInfo(width, height, encoding, False,
                         f"inconsistent size {width} x {height} with step {step}")
    if size < step * height:
        return FrameInfo(width, height, encoding, False,
                         f"data holds {size} bytes, step x height needs {step * height}")
    return FrameInfo(width, height, encoding, True, "")


def inspect_frame(message: Any, kind: str) -> FrameInfo:
    """:class:`FrameInfo` of a message; ``kind`` is ``compressed`` or ``raw``."""
    if kind == "compressed":
        return inspect_compressed(message.data, str(message.format))
    return inspect_raw(int(message.width), int(message.height), str(message.encoding),
                       int(message.step), len(message.data))


def decode_frame(message: Any, kind: str) -> np.ndarray:
    """The frame as an ``(H, W, 3)`` RGB uint8 array; :class:`FrameError` when it cannot be."""
    info = inspect_frame(message, kind)
    if not info.ok:
        raise FrameError(info.reason)
    if kind == "compressed":
        bgr = cv2.imdecode(as_uint8(message.data), cv2.IMREAD_COLOR)
        if bgr is None or bgr.shape[:2] != (info.height, info.width):
            raise FrameError("compressed frame does not decode at full size")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    channels, conversion = RAW_ENCODINGS[info.format]
    rows = as_uint8(message.data)[: int(message.step) * info.height]
    pixels = rows.reshape(info.height, int(message.step))[:, : info.width * channels]
    image = pixels.reshape(info.height, info.width, channels)
    if conversion is None:
        return np.ascontiguousarray(image)
    return cv2.cvtColor(np.ascontiguousarray(image), conversion)
