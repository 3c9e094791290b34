"""Fixtures of the tools tests (defined in tests/tools/_data.py): the small dataset,
another dataset with a different seed, and private copies to damage."""

from tests.tools._data import dataset, fresh_copy, other_dataset  # noqa: F401
