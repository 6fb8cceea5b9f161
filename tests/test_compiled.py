"""``dictionary.compiled.using``: one block's kernels fixed, whatever the environment says."""

import pytest

from dictionary import compiled


def test_using_fixes_the_choice_inside_and_restores_it(monkeypatch):
    monkeypatch.setenv("SPIRALKIT_KERNELS", "numpy")
    with compiled.using("compiled"):
        assert compiled.choice() == "compiled"
        with compiled.using("auto"):
            assert compiled.choice() == "auto"
        assert compiled.choice() == "compiled"
    assert compiled.choice() == "numpy"


def test_using_refuses_an_unknown_choice_and_changes_nothing():
    before = compiled.choice()
    with (
        pytest.raises(ValueError, match="kernels must be one of auto, numpy, compiled"),
        compiled.using("fast"),
    ):
        pass
    assert compiled.choice() == before
