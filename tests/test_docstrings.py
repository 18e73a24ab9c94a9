"""Every public function documents every argument (python-control's doc test, adapted)."""

import importlib
import inspect
import re

import pytest

MODULES = ["hrcmap.sim", "hrcmap.analysis", "hrcmap.sweeps", "hrcmap.reports",
           "hrcmap.sim.otg", "hrcmap.sim.penducobot", "hrcmap.validation"]


def _public_callables():
    for modname in MODULES:
        mod = importlib.import_module(modname)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if inspect.isfunction(obj):
                yield f"{modname}.{name}", obj
            elif inspect.isclass(obj) and hasattr(obj, "create"):
                yield f"{modname}.{name}.create", obj.create


@pytest.mark.parametrize(("qualname", "fn"), list(_public_callables()),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_public_arguments_are_documented(qualname, fn):
    doc = inspect.getdoc(fn)
    assert doc, f"{qualname} has no docstring"
    sig = inspect.signature(inspect.unwrap(fn))
    missing = []
    for pname, par in sig.parameters.items():
        if pname in ("self", "cls") or pname.startswith("_"):
            continue
        if par.kind in (par.VAR_POSITIONAL, par.VAR_KEYWORD):
            continue
        if not re.search(rf"(`{re.escape(pname)}`|\b{re.escape(pname)}\b\s*[:(])", doc):
            missing.append(pname)
    assert not missing, f"{qualname}: undocumented arguments {missing}"
