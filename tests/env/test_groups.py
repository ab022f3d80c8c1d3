"""Group names W-nx-ny-nz."""

from __future__ import annotations

import pytest

from spinback.env.groups import PAPER_GROUPS, Group, parse_group


def test_paper_groups() -> None:
    assert PAPER_GROUPS == (
        "100-0-0-0",
        "300-0-0-0",
        "100-1-1-3",
        "100-2-2-5",
        "300-1-1-3",
        "300-2-2-5",
    )
    g = parse_group("300-2-2-5")
    assert g == Group(name="300-2-2-5", spin_range=300.0, noise_mm=(2.0, 2.0, 5.0))
    assert parse_group("100-1-1-3").noise_mm == (1.0, 1.0, 3.0)
    assert all(parse_group(name).name == name for name in PAPER_GROUPS)


def test_other_names_and_passthrough() -> None:
    g = parse_group("250-0.5-1-2.5")
    assert g.spin_range == 250.0 and g.noise_mm == (0.5, 1.0, 2.5)
    assert parse_group(g) is g
    assert parse_group("0-0-0-0").spin_range == 0.0


@pytest.mark.parametrize(
    "bad",
    ["", "100", "100-1-1", "100-1-1-3-4", "a-1-1-3", "100--1-1-3", "inf-1-1-3", "100-nan-1-3"],
)
def test_bad_names(bad: str) -> None:
    with pytest.raises(ValueError, match="bad group name"):
        parse_group(bad)


def test_bad_values() -> None:
    with pytest.raises(ValueError, match="spin_range"):
        Group(name="x", spin_range=-1.0, noise_mm=(0, 0, 0))
    with pytest.raises(ValueError, match="noise_mm"):
        Group(name="x", spin_range=1.0, noise_mm=(0, 0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="a group name must be a string"):
        parse_group(100)  # type: ignore[arg-type]
