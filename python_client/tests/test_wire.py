"""The Python codec against the golden vectors that the Rust tests generate and check."""

import json
import pathlib
import random
import struct

import pytest

from excavator_gym import WireError, decode_request, decode_response, encode_request, encode_response

GOLDEN = pathlib.Path(__file__).resolve().parents[2] / "protocol" / "golden" / "vectors.json"
VECTORS = json.loads(GOLDEN.read_text())


@pytest.mark.parametrize("v", VECTORS, ids=[v["name"] for v in VECTORS])
def test_golden_vector_decodes_to_its_meaning_and_encodes_back(v):
    raw = bytes.fromhex(v["hex"])
    decode, encode = (decode_request, encode_request) if v["kind"] == "request" else (decode_response, encode_response)
    assert decode(raw) == v["meaning"]
    assert encode(v["meaning"]) == raw


def test_every_message_kind_is_covered():
    names = {v["name"] for v in VECTORS}
    assert len(names) == 16
    bodies = {next(iter(v["meaning"]["body"])) if isinstance(v["meaning"]["body"], dict) else v["meaning"]["body"] for v in VECTORS}
    assert bodies >= {"Spec", "CreateSession", "Reset", "Step", "StepBatch", "Close", "ListSessions", "Created", "Batch", "Closed", "Sessions", "Error"}


def step(action):
    return {"version": 1, "id": 7, "body": {"Step": {"session": [1] * 16, "action": action}}}


def test_hostile_bytes_raise_wire_errors():
    good = encode_request(step([0.0, 0.0, 0.0]))
    for n in range(len(good)):
        with pytest.raises(WireError):
            decode_request(good[:n])
    with pytest.raises(WireError, match="trailing"):
        decode_request(good + b"\0")
    huge = good[:32] + struct.pack("<Q", 1 << 60) + bytes(24)
    with pytest.raises(WireError, match="limit"):
        decode_request(huge)
    bad_tag = bytearray(good)
    bad_tag[12] = 99
    with pytest.raises(WireError, match="variant"):
        decode_request(bytes(bad_tag))


def test_random_bytes_never_raise_anything_but_wire_errors():
    rng = random.Random(0)
    for _ in range(20_000):
        b = bytes(rng.randrange(256) for _ in range(rng.randrange(64)))
        for decode in (decode_request, decode_response):
            try:
                decode(b)
            except WireError:
                pass
