"""The wire schema: typed blobs round-trip, and every malformed payload is refused."""

import msgpack
import numpy as np
import pytest

from acs_bridge.schema import PROTOCOL_VERSION, ProtocolError, array_field, decode, encode


def test_arrays_round_trip_with_dtype_and_shape() -> None:
    arrays = {"f4": np.arange(6, dtype=np.float32).reshape(2, 3),
              "f8": np.linspace(0, 1, 5), "b": np.array([True, False]),
              "u1": np.array([[1, 2]], dtype=np.uint8), "i4": np.array([-1], dtype=np.int32),
              "empty": np.zeros((0, 3))}
    out = decode(encode("frame", {"a": arrays, "n": np.int64(3)}))
    assert out["protocol"] == PROTOCOL_VERSION and out["kind"] == "frame" and out["n"] == 3
    for key, value in arrays.items():
        assert out["a"][key].dtype == value.dtype
        np.testing.assert_array_equal(out["a"][key], value)


def test_big_endian_arrays_travel_little_endian() -> None:
    out = decode(encode("frame", {"x": np.arange(3, dtype=">f8")}))["x"]
    assert out.dtype == np.dtype("<f8")
    np.testing.assert_array_equal(out, [0, 1, 2])


def test_unsupported_types_are_refused_on_encode() -> None:
    with pytest.raises(TypeError, match="complex128"):
        encode("frame", {"x": np.zeros(2, dtype=complex)})
    with pytest.raises(ValueError, match="unknown message kind"):
        encode("nonsense", {})


def raw(message: object) -> bytes:
    return msgpack.packb(message, use_bin_type=True)


@pytest.mark.parametrize(("payload", "code"), [
    (b"\xc1\xc1garbage", "malformed"),
    (b"", "malformed"),
    (raw([1, 2, 3]), "malformed"),
    (raw({"kind": "frame"}), "version"),
    (raw({"protocol": 99, "kind": "frame"}), "version"),
    (raw({"protocol": PROTOCOL_VERSION, "kind": "bogus"}), "bad_kind"),
    (raw({"protocol": PROTOCOL_VERSION, "kind": "frame",
          "x": {"dtype": "complex64", "shape": [1], "data": b"12345678"}}), "bad_dtype"),
    (raw({"protocol": PROTOCOL_VERSION, "kind": "frame",
          "x": {"dtype": "float32", "shape": [3], "data": b"1234"}}), "malformed"),
    (raw({"protocol": PROTOCOL_VERSION, "kind": "frame",
          "x": {"dtype": "float32", "shape": "3", "data": b"1234"}}), "malformed"),
    (raw({"protocol": PROTOCOL_VERSION, "kind": "frame", 1: 2}), "malformed"),
])
def test_bad_payloads_are_refused_with_a_code(payload: bytes, code: str) -> None:
    with pytest.raises(ProtocolError) as info:
        decode(payload)
    assert info.value.code == code and info.value.reason


def test_expected_kind_and_array_checks() -> None:
    with pytest.raises(ProtocolError, match="expected a 'command'"):
        decode(encode("frame", {}), "command")
    message = decode(encode("command", {"v": np.zeros((2, 3), np.float32)}))
    assert array_field(message, "v", (2, 3)).shape == (2, 3)
    with pytest.raises(ProtocolError, match="shape") as info:
        array_field(message, "v", (1, 3))
    assert info.value.code == "bad_shape"
    with pytest.raises(ProtocolError) as info:
        array_field(message, "v", (2, 3), kinds="b")
    assert info.value.code == "bad_dtype"
