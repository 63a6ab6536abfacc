"""The test tree's own rule: pytest imports test modules by basename (rootdir-relative
packages are not used here), so two test files with one name break collection."""

from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_test_module_basenames_are_unique():
    names = Counter(
        p.name for d in ("tests", "property_tests") for p in (ROOT / d).rglob("test_*.py")
    )
    assert [n for n, k in names.items() if k > 1] == []
