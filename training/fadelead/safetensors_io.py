"""Writer and reader of the safetensors format, as core/src/safetensors.cc reads and writes it.

Layout: an 8-byte little-endian header length N, N bytes of JSON (an object: tensor name ->
{"dtype", "shape", "data_offsets": [begin, end]} relative to the data section, plus an optional
"__metadata__" object of string -> string), then the raw little-endian tensor data.

The C++ reader (SafetensorsFile::Parse) refuses duplicate names, offsets past the end of the
file, byte counts that disagree with dtype x shape and overlapping ranges, and views F32 data in
place only when it is 4-byte aligned. So this writer, like SafetensorsWriter::Serialize, pads the
header with spaces to a multiple of 8 and orders the data by element size (largest first, then by
name), which aligns every tensor to its element size. The output is deterministic: the same
tensors give the same bytes (tests/python/make_golden_model.py relies on it).

No package beyond numpy (Debian has no safetensors package). BF16 has no numpy dtype: it is
written from float32 by rounding to nearest even (write side: pass bf16=True names) and read
back as float32.
"""

import json
import struct

import numpy as np

# numpy dtype -> safetensors dtype name, as core's DTypeName.
_NAMES = {
    np.dtype(np.float64): "F64",
    np.dtype(np.float32): "F32",
    np.dtype(np.float16): "F16",
    np.dtype(np.int64): "I64",
    np.dtype(np.int32): "I32",
    np.dtype(np.int16): "I16",
    np.dtype(np.int8): "I8",
    np.dtype(np.uint8): "U8",
    np.dtype(np.bool_): "BOOL",
}
_DTYPES = {v: k for k, v in _NAMES.items()}
_BF16 = "BF16"


class SafetensorsError(ValueError):
    """A malformed file; the message names the file and the tensor."""


def float_to_bf16_bits(values):
    """float32 -> uint16 bfloat16 bits, round to nearest even (NaN stays NaN)."""
    bits = np.ascontiguousarray(values, dtype=np.float32).view(np.uint32)
    rounding = ((bits >> 16) & 1) + np.uint32(0x7FFF)
    out = ((bits + rounding) >> 16).astype(np.uint16)
    nan = np.isnan(values)
    out[nan] = ((bits[nan] >> 16) | 0x40).astype(np.uint16)
    return out


def bf16_bits_to_float(bits):
    return (np.asarray(bits, dtype=np.uint16).astype(np.uint32) << 16).view(np.float32)


def serialize(tensors, metadata=None, bf16=()):
    """{name: np.ndarray} -> bytes. Names in `bf16` are stored as BF16 (from float32)."""
    arrays, names = {}, {}
    for name, value in tensors.items():
        if name == "__metadata__":
            raise ValueError("'__metadata__' is reserved for the metadata object")
        a = np.ascontiguousarray(value)
        if name in bf16:
            arrays[name], names[name] = float_to_bf16_bits(a.astype(np.float32)), _BF16
            continue
        if a.dtype not in _NAMES:
            raise ValueError(f"{name}: unsupported dtype {a.dtype}")
        arrays[name], names[name] = a, _NAMES[a.dtype]
    order = sorted(arrays, key=lambda k: (-arrays[k].dtype.itemsize, k))
    header = {}
    offset = 0
    for name in order:
        a = arrays[name]
        header[name] = {"dtype": names[name], "shape": list(a.shape),
                        "data_offsets": [offset, offset + a.nbytes]}
        offset += a.nbytes
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    text = json.dumps(header, sort_keys=True, separators=(",", ":")).encode()
    text += b" " * ((8 - len(text) % 8) % 8)
    parts = [struct.pack("<Q", len(text)), text]
    for name in order:
        a = arrays[name]
        parts.append(a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes())
    return b"".join(parts)


def write_safetensors(path, tensors, metadata=None, bf16=()):
    """Writes {name: np.ndarray} as safetensors (data ordered by element size, then name)."""
    data = serialize(tensors, metadata, bf16)
    with open(path, "wb") as f:
        f.write(data)


def parse(data, source="<bytes>"):
    """bytes -> ({name: np.ndarray (read-only views, BF16 widened to float32)}, metadata)."""
    def fail(what, name=None):
        where = f"{source}: tensor '{name}': " if name is not None else f"{source}: "
        raise SafetensorsError(where + what)

    if len(data) < 8:
        fail(f"{len(data)} bytes, fewer than the 8-byte header length")
    (n,) = struct.unpack("<Q", data[:8])
    if n > len(data) - 8:
        fail(f"header length {n} exceeds the {len(data) - 8} bytes after the length field")

    def no_duplicates(pairs):
        seen = {}
        for k, v in pairs:
            if k in seen:
                fail("name appears twice in the header", k)
            seen[k] = v
        return seen

    try:
        header = json.loads(bytes(data[8:8 + n]).decode("utf-8"), object_pairs_hook=no_duplicates)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        fail(f"header is not valid JSON: {e}")
    if not isinstance(header, dict):
        fail(f"header is a JSON {type(header).__name__}, not an object")
    body = memoryview(data)[8 + n:]
    metadata = header.pop("__metadata__", {}) or {}
    if not isinstance(metadata, dict) or not all(isinstance(v, str) for v in metadata.values()):
        fail("'__metadata__' is not an object of strings")
    out, ranges = {}, []
    for name, entry in header.items():
        if not isinstance(entry, dict):
            fail("entry is not an object", name)
        dtype = entry.get("dtype")
        if dtype != _BF16 and dtype not in _DTYPES:
            fail(f"unknown dtype {dtype!r}", name)
        shape = entry.get("shape")
        if not isinstance(shape, list) or not all(isinstance(d, int) and d >= 0 for d in shape):
            fail("'shape' is not a list of non-negative integers", name)
        offsets = entry.get("data_offsets")
        if (not isinstance(offsets, list) or len(offsets) != 2
                or not all(isinstance(o, int) for o in offsets)):
            fail("'data_offsets' is not [begin, end]", name)
        begin, end = offsets
        item = 2 if dtype == _BF16 else _DTYPES[dtype].itemsize
        nbytes = int(np.prod(shape, dtype=np.int64)) * item
        if not 0 <= begin <= end <= len(body):
            fail(f"data_offsets [{begin}, {end}] outside the {len(body)}-byte data section", name)
        if end - begin != nbytes:
            fail(f"{end - begin} bytes for {dtype} {shape} ({nbytes} expected)", name)
        raw = body[begin:end]
        if dtype == _BF16:
            a = bf16_bits_to_float(np.frombuffer(raw, dtype="<u2"))
        else:
            a = np.frombuffer(raw, dtype=_DTYPES[dtype].newbyteorder("<"))
        out[name] = a.reshape(shape)
        if nbytes:
            ranges.append((begin, end, name))
    ranges.sort()
    for (b0, e0, n0), (b1, _, n1) in zip(ranges, ranges[1:]):
        if b1 < e0:
            fail(f"byte range overlaps tensor '{n0}'", n1)
    return out, metadata


def read_safetensors(path):
    """Reads a file: ({name: np.ndarray}, metadata). Errors name the file and the tensor."""
    with open(path, "rb") as f:
        data = f.read()
    return parse(data, path)


def np32(t):
    """A torch tensor as a float32 numpy array."""
    return t.detach().cpu().numpy().astype(np.float32)
