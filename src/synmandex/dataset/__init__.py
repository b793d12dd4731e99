"""The on-disk dataset of keyframes and trajectories: schema, writer and reader (docs/dataset.md)."""

from synmandex.dataset.export import entry_records, export_dexgraspbench
from synmandex.dataset.schema import (
    FAILURE_LABELS,
    FAILURE_STAGE,
    FUNNEL_STAGES,
    PHASES,
    SCHEMA_VERSION,
    ObjectEntry,
    check_entry,
    funnel_counts,
)
from synmandex.dataset.store import STORE_NAME, Dataset, DatasetWriter, meta_hash, open_dataset
from synmandex.dataset.validate import (
    Validation,
    check_dataset,
    dataset_info,
    entry_problems,
    validate_dataset,
    value_problems,
)

__all__ = [
    "FAILURE_LABELS",
    "FAILURE_STAGE",
    "FUNNEL_STAGES",
    "PHASES",
    "SCHEMA_VERSION",
    "STORE_NAME",
    "Dataset",
    "DatasetWriter",
    "ObjectEntry",
    "Validation",
    "check_dataset",
    "check_entry",
    "dataset_info",
    "entry_problems",
    "entry_records",
    "export_dexgraspbench",
    "funnel_counts",
    "meta_hash",
    "open_dataset",
    "validate_dataset",
    "value_problems",
]
