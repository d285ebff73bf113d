"""The byte layout of a serialized FMU state, read from the FMU's own C sources.

A serialized state is a 96-byte header followed by the model's ``ModelData`` (model.h),
whose ``DiscreteState`` member is the model's (config.h). This module parses those two structs
from an FMU's ``sources/`` into :mod:`ctypes` structures (same alignment rules as the C
compiler), so tests can forge exactly one field of a state. Callers check that the mirror's
size equals the FMU's serialized size, so a changed struct fails loudly instead of silently
writing the wrong bytes.
"""

from __future__ import annotations

import ctypes as C
import re
import zipfile
from pathlib import Path

HEADER_SIZE = 96  # StateHeader in instance.c: magic[24], token[64], uint64 size
_TYPES = {"double": C.c_double, "int": C.c_int, "unsigned long": C.c_ulong,
          "unsigned int": C.c_uint, "uint64_t": C.c_uint64}
_FIELD = re.compile(r"^\s*(?P<type>[A-Za-z_][\w ]*?)\s+(?P<name>\w+)\s*(?:\[(?P<n>[^\]]+)\])?\s*;")


def _struct_body(text: str, name: str) -> str:
    m = (re.search(r"typedef struct(?:\s+\w+)?\s*\{(?P<body>[^{}]*)\}\s*" + name + r"\s*;",
                   text, re.S)
         or re.search(r"^struct " + name + r"\s*\{(?P<body>[^{}]*)\}\s*;", text, re.S | re.M))
    if m is None:
        raise ValueError(f"struct {name} not found")
    return re.sub(r"/\*.*?\*/", "", m.group("body"), flags=re.S)


def _defines(text: str) -> dict[str, int]:
    out: dict[str, int] = {}
    for name, value in re.findall(r"^#define (\w+) (-?\d+)\s*$", text, re.M):
        out[name] = int(value)
    # NX_ALLOC-style sizes: (N > 0 ? N : 1)
    for name, base in re.findall(r"^#define (\w+) \((\w+) > 0 \? \2 : 1\)", text, re.M):
        if base in out:
            out[name] = max(out[base], 1)
    return out


def _fields(body: str, types: dict[str, type], sizes: dict[str, int]) -> list[tuple]:
    fields = []
    for line in body.split(";"):
        line = line.strip()
        if not line:
            continue
        m = _FIELD.match(line + ";")
        if m is None or m.group("type") not in types:
            raise ValueError(f"cannot mirror the C field {line!r}")
        ctype = types[m.group("type")]
        n = m.group("n")
        if n is not None:
            ctype = ctype * (int(n) if n.isdigit() else sizes[n])
        fields.append((m.group("name"), ctype))
    return fields


class StateLayout:
    """ctypes mirror of ``ModelData`` for the FMU whose sources are ``config_h``/``model_h``."""

    def __init__(self, config_h: str, model_h: str):
        sizes = _defines(config_h + "\n" + model_h)
        self.discrete = type("DiscreteState", (C.Structure,),
                             {"_fields_": _fields(_struct_body(config_h, "DiscreteState"),
                                                  _TYPES, sizes)})
        types = dict(_TYPES, DiscreteState=self.discrete)
        self.model = type("ModelData", (C.Structure,),
                          {"_fields_": _fields(_struct_body(model_h, "ModelData"), types,
                                               sizes)})
        self.size = HEADER_SIZE + C.sizeof(self.model)

    @classmethod
    def of_fmu(cls, fmu_path: Path | str) -> StateLayout:
        with zipfile.ZipFile(fmu_path) as zf:
            return cls(zf.read("sources/config.h").decode(), zf.read("sources/model.h").decode())

    def decode(self, blob: bytes):
        """The ``ModelData`` of a serialized state (a copy)."""
        if len(blob) != self.size:
            raise ValueError(f"state of {len(blob)} bytes, the layout has {self.size}")
        return self.model.from_buffer_copy(blob, HEADER_SIZE)

    def encode(self, blob: bytes, model) -> bytes:
        """``blob`` with its body replaced by ``model``."""
        return blob[:HEADER_SIZE] + bytes(model)

    def discrete_fields(self, ctype) -> list[tuple[str, int, int]]:
        """(field name, byte offset in the blob, element count) of the ``DiscreteState`` fields
        whose element type is ``ctype``."""
        base = HEADER_SIZE + self.model.d.offset
        out = []
        for name, t in self.discrete._fields_:
            elem, n = (t._type_, t._length_) if hasattr(t, "_length_") else (t, 1)
            if elem is ctype:
                out.append((name, base + getattr(self.discrete, name).offset, n))
        return out

    def windows(self) -> list[tuple[str, int]]:
        """(field prefix, buffer length) of every ring buffer (``sK_buf``/count/head)."""
        return [(name[: -len("_buf")], t._length_) for name, t in self.discrete._fields_
                if name.endswith("_buf")]
