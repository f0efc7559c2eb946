"""Frame encoding: raw BGR pixels on one host, JPEG across hosts.

A frame sample's payload is the pixels; its attachment is a FrameHeader (JSON) that carries the
encoding, so a receiver needs nothing else to decode it. The Zenoh encoding of the sample says the
same for generic tools ('application/octet-stream;bgr8' or 'image/jpeg').
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

from fleetsight.proto.messages import FrameHeader

from .codec import decode_message, encode_message
from .errors import FrameDecodeError, FrameTooLarge
from .jpeg_header import jpeg_size

FrameEncoding = Literal["bgr8", "jpeg"]
ZENOH_ENCODINGS: dict[str, str] = {"bgr8": "application/octet-stream;bgr8", "jpeg": "image/jpeg"}


def encode_frame(
    image: np.ndarray, header: FrameHeader, *, jpeg_quality: int = 90
) -> tuple[bytes, str, bytes]:
    """(payload, zenoh encoding, attachment) for one frame.

    image: (H, W, 3) uint8, BGR. The header's width, height and encoding must describe it.
    """
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 BGR image, got {image.dtype} {image.shape}")
    if (header.height, header.width) != image.shape[:2]:
        raise ValueError("header size does not match the image")
    if header.encoding == "jpeg":
        ok, buffer = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        if not ok:
            raise ValueError("JPEG encoding failed")
        payload = buffer.tobytes()
    else:
        payload = np.ascontiguousarray(image).tobytes()
    return payload, ZENOH_ENCODINGS[header.encoding], encode_message(header)


def decode_frame(payload: bytes, attachment: bytes | None) -> tuple[np.ndarray, FrameHeader]:
    """The (H, W, 3) uint8 BGR image and its header; FrameDecodeError if either is unusable."""
    if attachment is None:
        raise FrameDecodeError("frame sample has no FrameHeader attachment")
    header = decode_message(attachment, FrameHeader)
    return decode_pixels(payload, header), header


def decode_pixels(
    payload: bytes, header: FrameHeader, max_width: int = 16384, max_height: int = 16384
) -> np.ndarray:
    """The (H, W, 3) uint8 BGR image ``header`` describes; FrameDecodeError if the payload is
    not that image. A JPEG's own size is read from its header first: one larger than
    ``max_width`` x ``max_height`` is refused (FrameTooLarge) and one of another size than the
    FrameHeader's (FrameDecodeError), both without decoding it."""
    shape = (header.height, header.width, 3)
    if header.encoding == "bgr8":
        if len(payload) != shape[0] * shape[1] * 3:
            raise FrameDecodeError(
                f"bgr8 payload has {len(payload)} bytes, header says {shape[1]}x{shape[0]}x3"
            )
        return np.frombuffer(payload, dtype=np.uint8).reshape(shape)
    width, height = jpeg_size(payload)
    if width > max_width or height > max_height:
        raise FrameTooLarge(
            f"JPEG header gives {width}x{height} pixels; the limit is {max_width}x{max_height}"
        )
    if (width, height) != (header.width, header.height):
        raise FrameDecodeError(
            f"JPEG header gives {width}x{height} pixels, FrameHeader says "
            f"{header.width}x{header.height}"
        )
    image = cv2.imdecode(np.frombuffer(payload, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise FrameDecodeError(f"JPEG payload of {len(payload)} bytes does not decode")
    if image.shape != shape:
        raise FrameDecodeError(f"JPEG decodes to {image.shape}, header says {shape}")
    return image
