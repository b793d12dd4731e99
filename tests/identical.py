"""``assert_identical``: two results equal to the bit, for cold-versus-warm cache tests."""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping

import numpy as np
import torch


def assert_identical(a: object, b: object, skip: Collection[str] = (), where: str = "") -> None:
    """Assert that ``a`` and ``b`` are the same value to the bit, recursively: arrays and
    tensors by dtype, shape and bytes, dataclasses and NamedTuples field by field (fields named
    in ``skip`` and private ones, such as a lazily filled ``_cache``, are not compared), lists,
    tuples and dicts item by item, a trimesh by its vertices and faces, an ndarray subclass
    as an ndarray, anything else by ``==``
    and type. ``where`` names the part in the failure message."""
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):  # a subclass (trimesh's) too
        a, b = a.view(np.ndarray), b.view(np.ndarray)
    assert type(a) is type(b), f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, torch.Tensor | np.ndarray):
        x = a.detach().cpu().numpy() if isinstance(a, torch.Tensor) else a
        y = b.detach().cpu().numpy() if isinstance(b, torch.Tensor) else np.asarray(b)
        assert (x.dtype, x.shape) == (y.dtype, y.shape), f"{where}: {x.dtype}{x.shape} != {y.dtype}{y.shape}"
        assert np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(y).tobytes(), (
            f"{where}: values differ"
        )
    elif hasattr(a, "_fields") and isinstance(a, tuple):  # a NamedTuple
        for name in a._fields:
            if name not in skip:
                assert_identical(getattr(a, name), getattr(b, name), skip, f"{where}.{name}")
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        for f in dataclasses.fields(a):
            if f.name not in skip and not f.name.startswith("_"):
                assert_identical(getattr(a, f.name), getattr(b, f.name), skip, f"{where}.{f.name}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), f"{where}: {len(a)} != {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_identical(x, y, skip, f"{where}[{i}]")
    elif isinstance(a, Mapping):
        assert isinstance(b, Mapping)
        assert a.keys() == b.keys(), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            assert_identical(a[k], b[k], skip, f"{where}[{k!r}]")
    elif type(a).__name__ == "Trimesh":
        assert_identical(a.vertices, b.vertices, skip, f"{where}.vertices")
        assert_identical(a.faces, b.faces, skip, f"{where}.faces")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"
