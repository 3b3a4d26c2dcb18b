"""The order `make test` hands the modules to its workers (tests/conftest.py): every module
the two lists name exists and none is in both, so a renamed or removed module cannot
silently fall back to the middle of the queue."""

from pathlib import Path

from conftest import HEAVY_FIRST, LIGHT_LAST, module_order

TESTS = Path(__file__).parent


def test_the_lists_name_existing_modules_each_once():
    for name in (*HEAVY_FIRST, *LIGHT_LAST):
        assert (TESTS / name).is_file(), name
    assert len(set(HEAVY_FIRST)) == len(HEAVY_FIRST)
    assert not set(HEAVY_FIRST) & set(LIGHT_LAST)


def test_heavy_first_then_the_rest_then_the_light_longest_first():
    light = sorted(LIGHT_LAST, key=module_order)
    assert [LIGHT_LAST[n] for n in light] == sorted(LIGHT_LAST.values(), reverse=True)
    order = sorted(["test_window.py", "test_unlisted.py", HEAVY_FIRST[1], HEAVY_FIRST[0],
                    "test_figures.py"], key=module_order)
    assert order == [HEAVY_FIRST[0], HEAVY_FIRST[1], "test_unlisted.py", "test_figures.py",
                     "test_window.py"]
