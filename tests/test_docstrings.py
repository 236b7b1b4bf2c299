"""Every public name of every module is documented (in the spirit of python-control's test)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import spherectl

# every module of every subpackage (``__main__`` modules run the command when imported)
MODULES = sorted(m.name[len("spherectl."):] for m in pkgutil.walk_packages(spherectl.__path__, "spherectl.")
                 if not m.name.endswith("__main__"))


@pytest.mark.parametrize("name", MODULES)
def test_module_documents_its_public_names(name):
    module = importlib.import_module(f"spherectl.{name}")
    assert inspect.getdoc(module), f"spherectl.{name} has no module docstring"
    assert hasattr(module, "__all__"), f"spherectl.{name} has no __all__"
    missing = []
    for public in module.__all__:
        obj = getattr(module, public)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            if not inspect.getdoc(obj):
                missing.append(public)
            if inspect.isclass(obj):
                for attr, value in vars(obj).items():
                    if not attr.startswith("_") and (inspect.isfunction(value) or isinstance(value, property)):
                        if not inspect.getdoc(value):
                            missing.append(f"{public}.{attr}")
    assert not missing, f"undocumented in spherectl.{name}: {missing}"
