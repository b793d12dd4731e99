"""Training data of the prior: grasp-set folders, the instance split and the shipped checkpoint.

A **data folder** is what ``synmandex human synthesize --out DIR`` writes (one
``<object>.npz/.json`` :class:`~synmandex.human.grasp_set.HumanGraspSet` per object, plus
``summary.json``), or what :func:`synmandex.human.prior.grab.save_grab_grasps` writes from
GRAB-style sequences. Every set's ``object_name`` (a library name or a mesh path) is
prepared (through the objects cache) for its surface points.

**Split by instance** (:func:`split_by_instance`): within each class, in manifest order
(instance seeds ascending), the first ``train_per_class`` instances train and the last
``heldout_per_class`` are held out; no instance is in both.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import NamedTuple

from synmandex.errors import AssetNotFoundError, DatasetError, ShapeError
from synmandex.human.grasp_set import HumanGraspSet, load_grasp_set
from synmandex.human.prior.model import PriorData
from synmandex.objects.manifest import Manifest

#: File name of the shipped checkpoint inside ``synmandex/human/prior/data``.
DEFAULT_CHECKPOINT = "human_prior_default.pt"


def default_checkpoint() -> Path:
    """Path of the checkpoint shipped with the package.

    Raises:
        AssetNotFoundError: the package was installed without it.
    """
    p = Path(str(resources.files("synmandex.human.prior").joinpath("data", DEFAULT_CHECKPOINT)))
    if not p.is_file():
        raise AssetNotFoundError(
            f"the shipped prior checkpoint is missing: {p}; train one with 'synmandex prior train'"
        )
    return p


class InstanceSplit(NamedTuple):
    """Disjoint training and held-out manifests."""

    train: Manifest
    heldout: Manifest


def split_by_instance(manifest: Manifest, train_per_class: int, heldout_per_class: int = 1) -> InstanceSplit:
    """Per class: the first ``train_per_class`` instances train, the last ``heldout_per_class`` are held out.

    Raises:
        ShapeError: a count below 0 (train below 1), or a class with fewer instances than both need.
    """
    if train_per_class < 1 or heldout_per_class < 0:
        raise ShapeError(
            f"need train_per_class >= 1, heldout_per_class >= 0, got {train_per_class}, {heldout_per_class}"
        )
    by_class: dict[str, list[int]] = {}
    for i, e in enumerate(manifest.entries):
        by_class.setdefault(e.class_name, []).append(i)
    train, held = [], []
    for cls in sorted(by_class):
        idx = by_class[cls]
        if len(idx) < train_per_class + heldout_per_class:
            raise ShapeError(
                f"class {cls} has {len(idx)} instances, fewer than {train_per_class} + {heldout_per_class}"
            )
        train += idx[:train_per_class]
        held += idx[len(idx) - heldout_per_class :] if heldout_per_class else []
    entries = manifest.entries
    return InstanceSplit(
        Manifest(manifest.seed, tuple(entries[i] for i in train)),
        Manifest(manifest.seed, tuple(entries[i] for i in held)),
    )


def load_grasp_dir(data_dir: str | Path) -> list[HumanGraspSet]:
    """Every grasp set in ``data_dir`` (sorted by file name), skipping ``summary.json``.

    Raises:
        AssetNotFoundError: ``data_dir`` is not a folder.
        DatasetError: it holds no grasp set, or one that cannot be read.
    """
    d = Path(data_dir)
    if not d.is_dir():
        raise AssetNotFoundError(f"prior training data folder not found: {d}")
    sets = []
    for js in sorted(d.glob("*.json")):
        if js.name == "summary.json":
            continue
        try:
            is_set = "object_name" in json.loads(js.read_text())
        except (OSError, ValueError) as exc:
            raise DatasetError(f"cannot read {js}: {exc}") from exc
        if is_set:
            sets.append(load_grasp_set(js))
    if not sets:
        raise DatasetError(
            f"{d} holds no grasp sets (<object>.npz + .json from 'synmandex human synthesize')"
        )
    return sets


def load_training_data(
    data_dir: str | Path, n_points: int = 1024, cache_dir: str | Path | None = None
) -> PriorData:
    """The labelled two-hand-layout :class:`PriorData` of a data folder (objects prepared on the way,
    through the objects cache ``cache_dir``, default :func:`~synmandex.objects.cache.cache_root`)."""
    from synmandex.human.prior.pregrasp import pregrasp_prior_data
    from synmandex.objects import prepare

    sets = [g for g in load_grasp_dir(data_dir) if len(g)]
    if not sets:
        raise DatasetError(f"every grasp set in {data_dir} is empty")
    return pregrasp_prior_data(sets, [prepare(g.object_name, cache_dir=cache_dir) for g in sets], n_points)
