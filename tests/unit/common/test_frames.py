import numpy as np
import pytest

from fleetsight.common.errors import FrameDecodeError, NotJson
from fleetsight.common.frames import decode_frame, encode_frame
from fleetsight.proto.messages import FrameHeader


def header(encoding: str, width: int = 64, height: int = 48) -> FrameHeader:
    return FrameHeader(
        camera_id="cam0", seq=3, capture_ns=10, width=width, height=height, encoding=encoding
    )


def image() -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)


def test_raw_round_trip_is_exact():
    payload, encoding, attachment = encode_frame(image(), header("bgr8"))
    assert encoding == "application/octet-stream;bgr8" and len(payload) == 48 * 64 * 3
    decoded, decoded_header = decode_frame(payload, attachment)
    assert np.array_equal(decoded, image()) and decoded_header.seq == 3


def test_jpeg_round_trip_is_close():
    smooth = np.tile(np.linspace(0, 255, 64, dtype=np.uint8)[None, :, None], (48, 1, 3))
    payload, encoding, attachment = encode_frame(smooth, header("jpeg"), jpeg_quality=95)
    assert encoding == "image/jpeg" and payload[:2] == b"\xff\xd8"
    decoded, _ = decode_frame(payload, attachment)
    assert np.abs(decoded.astype(int) - smooth).mean() < 3


def test_bad_frames_are_rejected():
    payload, _, attachment = encode_frame(image(), header("bgr8"))
    with pytest.raises(FrameDecodeError, match="no FrameHeader"):
        decode_frame(payload, None)
    with pytest.raises(FrameDecodeError, match="bytes"):
        decode_frame(payload[:-1], attachment)
    with pytest.raises(NotJson):
        decode_frame(payload, b"garbage")
    _, _, jpeg_attachment = encode_frame(image(), header("jpeg"))
    with pytest.raises(FrameDecodeError, match="JPEG marker expected"):
        decode_frame(b"\xff\xd8 not a jpeg", jpeg_attachment)
    _, _, wrong_size = encode_frame(np.zeros((10, 10, 3), np.uint8), header("jpeg", 10, 10))
    jpeg_payload, _, _ = encode_frame(image(), header("jpeg"))
    with pytest.raises(FrameDecodeError, match="FrameHeader says 10x10"):
        decode_frame(jpeg_payload, wrong_size)


def test_encode_checks_the_image():
    with pytest.raises(ValueError):
        encode_frame(np.zeros((48, 64), np.uint8), header("bgr8"))
    with pytest.raises(ValueError):
        encode_frame(np.zeros((10, 64, 3), np.uint8), header("bgr8"))
