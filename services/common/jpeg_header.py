"""A JPEG file's width and height, read from its frame header (SOF marker) without decoding.

A hostile frame can claim any size in its FrameHeader and carry a JPEG of another: the size the
decoder would allocate for is the one in the JPEG's own SOF segment, so that is what the detector
checks before calling OpenCV. Pure Python (the gateway's import rules forbid cv2).
"""

from __future__ import annotations

from .errors import FrameDecodeError

_SOI = b"\xff\xd8"
_SOS = 0xDA
_EOI = 0xD9
# Start-of-frame markers: baseline, extended, progressive, lossless, differential and arithmetic
# variants. C4 (DHT), C8 (JPG) and CC (DAC) share the range but are not frames.
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
# Markers that stand alone, without a length field.
_STANDALONE = frozenset(range(0xD0, 0xD8)) | {0x01}


def jpeg_size(data: bytes) -> tuple[int, int]:
    """(width, height) in pixels from the first SOF segment; FrameDecodeError when ``data`` is
    not a JPEG, is cut before its frame header, or defers its height to a DNL marker."""
    if not data.startswith(_SOI):
        raise FrameDecodeError(f"JPEG payload of {len(data)} bytes does not start with SOI")
    position = 2
    end = len(data)
    while position + 4 <= end:
        if data[position] != 0xFF:
            raise FrameDecodeError(f"JPEG marker expected at byte {position}")
        marker = data[position + 1]
        if marker == 0xFF:  # fill byte before a marker
            position += 1
            continue
        if marker in _STANDALONE:
            position += 2
            continue
        if marker in (_SOS, _EOI):
            break
        length = int.from_bytes(data[position + 2 : position + 4], "big")
        if length < 2:
            raise FrameDecodeError(f"JPEG segment at byte {position} has length {length}")
        if marker in _SOF:
            if position + 9 > end:
                break
            height = int.from_bytes(data[position + 5 : position + 7], "big")
            width = int.from_bytes(data[position + 7 : position + 9], "big")
            if height == 0 or width == 0:
                raise FrameDecodeError(f"JPEG frame header gives {width}x{height} pixels")
            return width, height
        position += 2 + length
    raise FrameDecodeError(f"JPEG payload of {len(data)} bytes has no frame header (SOF)")
