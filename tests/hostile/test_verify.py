"""verify flags every hostile shard, naming the file and the check: the file checks
(size / sha256) when the manifest still holds the old checksum, the mutation's content
check once the manifest is re-signed; a spec finding says dataset, expected and found,
a per-view finding the global frame and the drone."""

from __future__ import annotations

import pytest

from swarmgen.tools.verify import verify_dataset
from tests.hostile.mutations import DRONE, FRAME, MUTATIONS, normalise


@pytest.mark.parametrize("mutation", MUTATIONS, ids=str)
def test_unsigned_mutation_is_caught_by_the_checksums(hostile, mutation):
    root, path = hostile(mutation, resign=False)
    for contents in (False, True):
        r = verify_dataset(root, contents=contents)
        assert [(p.path, p.check) for p in r.findings] in ([(path, "size")], [(path, "sha256")]), r.text()
        assert r.problems[0].startswith(f"{path}: ")


@pytest.mark.parametrize("mutation", MUTATIONS, ids=str)
def test_resigned_mutation_is_caught_by_its_check(hostile, mutation):
    root, path = hostile(mutation, resign=True)
    assert verify_dataset(root, contents=False).ok  # the checksums agree: only the contents can tell
    r = verify_dataset(root)
    assert r.findings and all(p.path == path for p in r.findings), r.text()
    assert all(line.startswith(f"{path}: ") and "\n" not in line for line in r.problems)
    mine = [p for p in r.findings if p.check == mutation.check]
    assert mine, f"{mutation.check} did not flag it: {r.text()}"
    line = str(mine[0])
    assert line.endswith(f"[check: {mutation.check}]")
    if mutation.dataset is not None:
        assert mutation.dataset in line, line
    if mutation.expected is not None:
        expected, found = line.split("expected ", 1)[1].split(", found ", 1)
        assert normalise(expected).startswith(normalise(mutation.expected)), line
        assert any(normalise(f) in normalise(found) for f in mutation.found), line
    if mutation.frame is not None:
        assert f"frame {FRAME}, drone {DRONE}" in line, line


def test_only_the_spec_says_what_a_widened_depth_is(hostile):
    """A float64 or byte-swapped depth holds the same values: no value check can see
    it, the dtype check against the spec must (the case verify missed)."""
    from tests.hostile.mutations import BY_NAME

    for name, found in (("depth_float64", "float64"), ("depth_byteswapped", "float32 big-endian")):
        root, path = hostile(BY_NAME[name])
        r = verify_dataset(root)
        assert [p.check for p in r.findings] == ["spec"], r.text()
        assert (f"{path}: dataset 'depth': expected float32 (2, 4, 32, 32), found {found} (2, 4, 32, 32); "
                "delete it and rerun") in r.problems[0]
