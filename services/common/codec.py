"""JSON message encoding and the validation of everything that arrives from the wire.

Decoding is the edge of a service: pydantic errors are translated here, once, into the
MessageRejected subclass whose ``reason`` is counted in the service status.
"""

from __future__ import annotations

from typing import TypeVar

import pydantic

from fleetsight.proto.messages import Envelope

from .errors import InvalidMessage, MessageRejected, NonFiniteValue, NotJson, WrongSchema

M = TypeVar("M", bound=Envelope)

JSON_ENCODING = "application/json"
_MAX_DETAIL = 300


def encode_message(message: Envelope) -> bytes:
    """Compact UTF-8 JSON with field aliases (``schema``, not ``schema_``)."""
    return message.model_dump_json(by_alias=True).encode()


def zenoh_encoding_of(message_type: type[Envelope]) -> str:
    """The Zenoh encoding string a message travels with, e.g.
    'application/json;fleetsight.trackset.v1'."""
    return f"{JSON_ENCODING};{message_type.model_fields['schema_'].default}"


def decode_message(payload: bytes, message_type: type[M]) -> M:
    """Parse and validate one message; raises a MessageRejected subclass naming the reason."""
    try:
        return message_type.model_validate_json(payload)
    except pydantic.ValidationError as error:
        raise _classify(error, message_type) from error


def _classify(error: pydantic.ValidationError, message_type: type[Envelope]) -> MessageRejected:
    problems = error.errors(include_url=False, include_input=False)
    kinds = {p["type"] for p in problems}
    first = problems[0]
    where = ".".join(str(part) for part in first["loc"]) or "(root)"
    detail = f"{message_type.__name__}: {where}: {first['msg']}"[:_MAX_DETAIL]
    if "json_invalid" in kinds or "json_type" in kinds:
        return NotJson(detail)
    if any(tuple(p["loc"]) == ("schema",) for p in problems):
        expected = message_type.model_fields["schema_"].default
        return WrongSchema(f"expected schema {expected!r}; {detail}")
    if "finite_number" in kinds:
        return NonFiniteValue(detail)
    return InvalidMessage(detail)
