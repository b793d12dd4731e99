"""The exception hierarchy and its messages."""

from __future__ import annotations

import pytest

from synmandex import errors
from synmandex._optional import require


def test_unknown_name_lists_choices() -> None:
    exc = errors.UnknownNameError("hand", "xhnd", ["xhand_right", "xhand_left"])
    assert str(exc) == "unknown hand 'xhnd'; known: xhand_left, xhand_right"
    assert isinstance(exc, LookupError)
    assert isinstance(exc, errors.SynmandexError)


def test_check_choice() -> None:
    assert errors.check_choice("protocol", "lift", ["lift", "six-dir"]) == "lift"
    with pytest.raises(errors.UnknownNameError, match="known: lift, six-dir"):
        errors.check_choice("protocol", "lft", ["lift", "six-dir"])


@pytest.mark.parametrize(
    ("cls", "base"),
    [
        (errors.ConfigError, ValueError),
        (errors.ShapeError, ValueError),
        (errors.NonFiniteError, ValueError),
        (errors.AssetNotFoundError, FileNotFoundError),
        (errors.DescriptionError, ValueError),
        (errors.MeshError, ValueError),
        (errors.DatasetError, ValueError),
        (errors.CacheEntryError, ValueError),
        (errors.SimulationError, RuntimeError),
        (errors.ServiceError, ConnectionError),
        (errors.ReplyFormatError, ValueError),
    ],
)
def test_hierarchy(cls: type[Exception], base: type[Exception]) -> None:
    assert issubclass(cls, errors.SynmandexError)
    assert issubclass(cls, base)


def test_optional_dependency_names_the_extra() -> None:
    with pytest.raises(errors.OptionalDependencyError, match=r"pip install 'synmandex\[ray\]'") as info:
        require("synmandex_no_such_module", "ray", "cluster runs")
    assert isinstance(info.value, ImportError)
    assert require("json", "dev", "json").dumps([1]) == "[1]"
