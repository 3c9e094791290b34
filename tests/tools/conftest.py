"""Fixtures of the tools tests (defined in tests/tools/_data.py): the small dataset,
another dataset with a different seed, and private copies to damage."""

from tests.tools import _data

dataset, fresh_copy, other_dataset = _data.dataset, _data.fresh_copy, _data.other_dataset
