"""What a validation worker process runs: scenes cached per worker, protocols over chunks.

This module, and everything it imports (MuJoCo, numpy, the sim configs, records, scenes and
protocols), is importable without torch, so that a worker process starts in a fraction of a
second: the pool in :mod:`synmandex.sim.evaluate` sends each chunk its scene's MJCF text and
the hands' names (:class:`~synmandex.sim.scene.HandNames`), never a torch model.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

from synmandex.sim.config import SimConfig
from synmandex.sim.protocol import Verdict, get_protocol
from synmandex.sim.record import GraspRecord
from synmandex.sim.scene import HandLayout, Scene

_SCENES: dict[str, Scene] = {}
_MAX_SCENES = 16  # keep a worker's memory bounded over many objects


def cached_scene(xml: str, hands: Sequence[HandLayout]) -> Scene:
    """The compiled scene of ``xml`` (compiled once per process; see :meth:`Scene.reset`)."""
    key = hashlib.sha256(xml.encode()).hexdigest()
    if key not in _SCENES:
        if len(_SCENES) >= _MAX_SCENES:
            _SCENES.clear()
        _SCENES[key] = Scene(xml, hands)
    return _SCENES[key]


def run_chunk(
    xml: str, hands: Sequence[HandLayout], records: Sequence[GraspRecord], protocol: str, config: SimConfig
) -> list[Verdict]:
    """Verdicts of ``records`` (all of one scene) under ``protocol``, in order."""
    scene = cached_scene(xml, hands)
    run = get_protocol(protocol)
    return [run(scene, r, config) for r in records]
