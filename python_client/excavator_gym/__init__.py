"""Python client of the excavator simulation server (see ``protocol/WIRE.md``)."""

from .wire import (
    MAX_MESSAGE_BYTES,
    PROTOCOL_VERSION,
    WireError,
    decode_request,
    decode_response,
    encode_request,
    encode_response,
)

__all__ = [
    "MAX_MESSAGE_BYTES",
    "PROTOCOL_VERSION",
    "WireError",
    "decode_request",
    "decode_response",
    "encode_request",
    "encode_response",
]
