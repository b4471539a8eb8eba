"""Hypothesis strategies for the state-file readers' tests: any JSON value, and a
valid value most of the time (so a reader meets both whole documents and odd fields)."""

from __future__ import annotations

from typing import Any

from hypothesis import strategies as st


def any_json(text: int | None, items: int, keys: int | None = None, entries: int | None = None,
             leaves: int = 12, nan: bool = True) -> st.SearchStrategy[Any]:  # fmt: skip
    """Any JSON value: strings of at most ``text`` characters (None: any), lists of at
    most ``items``, objects of at most ``entries`` (default ``items``) with keys of at
    most ``keys`` characters (default ``text``), at most ``leaves`` scalars in all."""
    keys = text if keys is None else keys
    entries = items if entries is None else entries
    scalar = (st.none() | st.booleans() | st.integers() | st.floats(allow_nan=nan)
              | st.text(max_size=text))  # fmt: skip
    return st.recursive(
        scalar,
        lambda inner: (
            st.lists(inner, max_size=items)
            | st.dictionaries(st.text(max_size=keys), inner, max_size=entries)
        ),
        max_leaves=leaves,
    )


def mostly(valid: st.SearchStrategy[Any], other: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """``valid`` nine times in ten, else ``other`` (any JSON value)."""
    return st.sampled_from(range(10)).flatmap(lambda k: other if k == 9 else valid)
