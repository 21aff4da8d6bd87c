"""tests.helpers.RunIf: one skipif mark per test, asking only the conditions the test names, its reason
naming every one that does not hold here."""

from __future__ import annotations

import pytest

from tests import helpers
from tests.helpers import RunIf


def _never_asked() -> bool:
    raise AssertionError("a condition the test did not name was asked")


def test_a_condition_that_holds_runs_the_test(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(helpers.CONDITIONS, "cuda", (_never_asked, "needs a CUDA device"))
    mark = RunIf(module="json")
    assert mark.name == "skipif" and mark.args == (False,)


def test_the_reason_names_every_unmet_condition(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(helpers.CONDITIONS, "cuda", (lambda: False, "needs a CUDA device"))
    monkeypatch.setitem(helpers.CONDITIONS, "libero", (lambda: True, "LIBERO is installed by `make install`"))
    monkeypatch.setitem(helpers.CONDITIONS, "linux_proc", (_never_asked, "reads /proc (Linux)"))
    mark = RunIf(cuda=True, libero=True, module="no_such_module_here")
    assert mark.args == (True,)
    assert mark.kwargs["reason"] == "needs a CUDA device; needs the no_such_module_here module"


def test_the_conditions_read_this_machine(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    import vla.models.encoders.weights as weights

    monkeypatch.setattr(weights, "weights_dir", lambda: tmp_path)
    assert RunIf(mobilenet_weights=True).args == (True,)  # not extracted into this folder
    (tmp_path / weights.MOBILENET_V2.name).write_bytes(b"")
    assert RunIf(mobilenet_weights=True).args == (False,)
    assert helpers.importable("json") and not helpers.importable("no_such_module_here")


def test_naming_no_condition_is_refused() -> None:
    with pytest.raises(TypeError, match=r"RunIf\(\) names no condition: pass one of cuda, linux_proc"):
        RunIf()
