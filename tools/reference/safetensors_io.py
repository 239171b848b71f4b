"""Minimal numpy reader/writer for the safetensors format (no `safetensors` package needed).

File layout: u64 little-endian N, then N bytes of JSON header, then the byte buffer.
Header: {"name": {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}, ...,
         "__metadata__": {str: str}}  -- offsets are relative to the start of the buffer.

`load(path) -> (tensors, metadata)`; BF16 tensors are returned as float32.
`save(path, tensors, metadata=None, dtypes=None)`; `dtypes` may map a name to "BF16" to store a
float array as bfloat16 (round to nearest even).
Every header field is validated the way the official library does (tensors must tile the
buffer exactly, in offset order, without gaps or overlaps); a bad file raises ValueError.
"""
import json
import struct

import numpy as np

# safetensors dtype -> numpy dtype of the stored bytes (BF16 is stored as raw uint16).
_DTYPES = {
    "F32": np.dtype("<f4"),
    "F16": np.dtype("<f2"),
    "BF16": np.dtype("<u2"),
    "I64": np.dtype("<i8"),
    "I32": np.dtype("<i4"),
    "U8": np.dtype("u1"),
    "I8": np.dtype("i1"),
}
_FROM_NUMPY = {
    np.dtype("float32"): "F32",
    np.dtype("float16"): "F16",
    np.dtype("int64"): "I64",
    np.dtype("int32"): "I32",
    np.dtype("uint8"): "U8",
    np.dtype("int8"): "I8",
}
MAX_HEADER_BYTES = 100 * 1024 * 1024  # same limit as the official implementation


def bf16_bits_to_f32(bits):
    """uint16 bfloat16 bit patterns -> float32 (exact)."""
    return (bits.astype(np.uint32) << 16).view(np.float32)


def f32_to_bf16_bits(x):
    """float32 -> uint16 bfloat16 bits, round to nearest even; NaN stays NaN."""
    u = np.ascontiguousarray(x, dtype=np.float32).view(np.uint32)
    rounded = ((u + 0x7FFF + ((u >> 16) & 1)) >> 16).astype(np.uint16)
    nan = np.isnan(x)
    rounded[nan] = ((u[nan] >> 16) | 0x0040).astype(np.uint16)  # keep a quiet NaN
    return rounded


def _parse_header(raw, path):
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: header is not valid UTF-8 JSON: {e}") from None
    if not isinstance(header, dict):
        raise ValueError(f"{path}: header must be a JSON object")
    return header


def load(path):
    """Read a safetensors file. Returns (dict name -> np.ndarray, metadata dict str -> str)."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 8:
        raise ValueError(f"{path}: file is {len(data)} bytes, shorter than the 8-byte header length")
    (hlen,) = struct.unpack("<Q", data[:8])
    if hlen > MAX_HEADER_BYTES:
        raise ValueError(f"{path}: header length {hlen} exceeds the {MAX_HEADER_BYTES}-byte limit")
    if 8 + hlen > len(data):
        raise ValueError(f"{path}: header length {hlen} runs past the end of the file ({len(data)} bytes)")
    header = _parse_header(data[8:8 + hlen], path)
    buf = memoryview(data)[8 + hlen:]

    metadata = header.pop("__metadata__", None) or {}
    if not isinstance(metadata, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()):
        raise ValueError(f"{path}: __metadata__ must be an object of string -> string")

    entries = []
    for name, info in header.items():
        if not isinstance(info, dict):
            raise ValueError(f"{path}: tensor {name!r}: entry is not an object")
        dtype, shape, offs = info.get("dtype"), info.get("shape"), info.get("data_offsets")
        if dtype not in _DTYPES:
            raise ValueError(f"{path}: tensor {name!r}: unsupported dtype {dtype!r} "
                             f"(supported: {', '.join(_DTYPES)})")
        if (not isinstance(shape, list)
                or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape)):
            raise ValueError(f"{path}: tensor {name!r}: shape {shape!r} is not a list of non-negative ints")
        if (not isinstance(offs, list) or len(offs) != 2
                or not all(isinstance(o, int) and not isinstance(o, bool) for o in offs)):
            raise ValueError(f"{path}: tensor {name!r}: data_offsets {offs!r} is not [begin, end]")
        begin, end = offs
        if not 0 <= begin <= end <= len(buf):
            raise ValueError(f"{path}: tensor {name!r}: data_offsets [{begin}, {end}] outside the "
                             f"{len(buf)}-byte data buffer")
        nbytes = int(np.prod(shape, dtype=np.int64)) * _DTYPES[dtype].itemsize
        if end - begin != nbytes:
            raise ValueError(f"{path}: tensor {name!r}: {dtype}{shape} needs {nbytes} bytes but "
                             f"data_offsets span {end - begin}")
        entries.append((begin, end, name, dtype, shape))

    # Tensors must tile the buffer exactly (no gaps, no overlap), as the official reader checks.
    pos = 0
    for begin, end, name, _, _ in sorted(entries):
        if begin != pos:
            what = "overlaps the previous tensor" if begin < pos else f"leaves a gap at byte {pos}"
            raise ValueError(f"{path}: tensor {name!r}: data_offsets [{begin}, {end}] {what}")
        pos = end
    if pos != len(buf):
        raise ValueError(f"{path}: data buffer is {len(buf)} bytes but tensors cover only {pos}")

    tensors = {}
    for begin, end, name, dtype, shape in entries:
        arr = np.frombuffer(buf[begin:end], dtype=_DTYPES[dtype]).reshape(shape)
        if dtype == "BF16":
            arr = bf16_bits_to_f32(arr)
        tensors[name] = np.array(arr, dtype=arr.dtype.newbyteorder("="))  # own, writable, native
    return tensors, dict(metadata)


def save(path, tensors, metadata=None, dtypes=None):
    """Write a dict name -> array (numpy or anything with .numpy()) to a safetensors file.

    `dtypes` optionally maps names to a stored dtype ("BF16" is the only conversion offered);
    otherwise the array's own dtype must be one of F32/F16/I64/I32/U8/I8 (float64 is refused
    rather than silently narrowed).
    """
    dtypes = dtypes or {}
    header, chunks, pos = {}, [], 0
    if metadata:
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()):
            raise ValueError("metadata must map str -> str")
        header["__metadata__"] = dict(metadata)
    for name, value in tensors.items():
        if name == "__metadata__":
            raise ValueError("'__metadata__' is reserved and cannot be a tensor name")
        if hasattr(value, "detach"):
            value = value.detach().cpu().numpy()
        arr = np.asarray(value)
        want = dtypes.get(name)
        if want == "BF16":
            raw, dt = f32_to_bf16_bits(arr.astype(np.float32)), "BF16"
        elif want is None:
            if arr.dtype not in _FROM_NUMPY:
                raise ValueError(f"tensor {name!r}: numpy dtype {arr.dtype} not supported "
                                 f"(cast to float32 etc. first)")
            dt = _FROM_NUMPY[arr.dtype]
            raw = arr.astype(_DTYPES[dt])
        else:
            raise ValueError(f"tensor {name!r}: only 'BF16' may be requested in dtypes, got {want!r}")
        raw = np.ascontiguousarray(raw).tobytes()
        header[name] = {"dtype": dt, "shape": [int(s) for s in arr.shape],
                        "data_offsets": [pos, pos + len(raw)]}
        chunks.append(raw)
        pos += len(raw)
    hjson = json.dumps(header, separators=(",", ":")).encode("utf-8")
    hjson += b" " * (-len(hjson) % 8)  # pad so the buffer starts 8-byte aligned
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(hjson)))
        f.write(hjson)
        for c in chunks:
            f.write(c)
