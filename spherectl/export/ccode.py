"""C source pieces of an exported library: modules, templates, const arrays, identifiers.

A generated library is a list of :class:`CModule` objects -- a public header and its sources --
that the build files (``Makefile``, ``CMakeLists.txt``) compile together. The controllers'
modules come from the C templates shipped in ``spherectl/export/templates`` (package data),
filled in with the design's numbers: a placeholder ``@NAME@`` is replaced by its value and a
leftover placeholder is an error, so a template and its filler cannot drift apart silently.
:func:`casadi_module` turns named CasADi Functions into one more module with CasADi's own code
generator (the route for a model or an estimator: dynamics, discretisation, sensor models and
their Jacobians), so a later estimator is added to an export as another module.

Numbers are written with 17 significant digits (``repr`` of a double round-trips exactly), so the
double-precision build holds the very values the Python design computed.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from importlib.resources import files

import numpy as np

from ..exceptions import ParameterError

__all__ = ["CModule", "c_identifier", "c_number", "c_array", "render_template", "template_text", "casadi_module"]

_PLACEHOLDER = re.compile(r"@([A-Z0-9_]+)@")
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split())


@dataclass(frozen=True)
class CModule:
    """One part of a generated library.

    Attributes
    ----------
    name : str
        What it is (``"lqr"``, ``"mpc"``, ``"estimator"``), for the manifest.
    headers : dict of str to str
        File name (under ``include/``) -> text: the public API.
    sources : dict of str to str
        File name (under ``src/``) -> text: the C sources and internal headers.
    """

    name: str
    headers: dict = field(default_factory=dict)
    sources: dict = field(default_factory=dict)

    @property
    def c_files(self) -> list[str]:
        """The ``.c`` sources (compiled), in a fixed order."""
        return sorted(f for f in self.sources if f.endswith(".c"))


def c_identifier(name: str, *, what: str = "prefix") -> str:
    """*name* if it is a valid C identifier for the library's symbols (lower case, digits and ``_``,
    not starting with a digit, not a keyword), else :class:`~spherectl.exceptions.ParameterError`."""
    if not isinstance(name, str) or not re.fullmatch(r"[a-z_][a-z0-9_]{0,40}", name) or name in _C_KEYWORDS:
        raise ParameterError(f"{what} = {name!r} is not allowed: it must be a C identifier of lower-case letters, "
                             "digits and '_' (not starting with a digit, at most 41 characters, not a C keyword), "
                             "e.g. 'lqr_cruise'")
    return name


def c_number(value: float) -> str:
    """A C floating literal that round-trips the double *value* (17 significant digits)."""
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"value {v!r} cannot be written as a C constant (finite numbers only)")
    text = repr(v)
    return text if any(ch in text for ch in ".eE") else text + ".0"


def c_array(ctype: str, name: str, values, *, comment: str = "", per_line: int = 4) -> str:
    """A ``const`` C array definition of *values* (any shape; nested braces follow the shape)."""
    arr = np.asarray(values, dtype=float)
    dims = "".join(f"[{n}]" for n in arr.shape)

    def body(a, depth):
        if a.ndim == 1:
            items = [c_number(v) for v in a]
            lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
            pad = "    " * (depth + 1)
            return "{\n" + ",\n".join(pad + line for line in lines) + "\n" + "    " * depth + "}"
        inner = [body(sub, depth + 1) for sub in a]
        pad = "    " * (depth + 1)
        return "{\n" + ",\n".join(pad + text for text in inner) + "\n" + "    " * depth + "}"

    head = f"/* {comment} */\n" if comment else ""
    return f"{head}const {ctype} {name}{dims} = {body(arr, 0)};\n"


def template_text(name: str) -> str:
    """The text of the packaged C template *name* (``spherectl/export/templates/NAME``)."""
    path = files(__package__) / "templates" / name
    return path.read_text()


def render_template(name: str, values: dict) -> str:
    """Template *name* with every ``@KEY@`` replaced by ``values[KEY]``.

    Raises
    ------
    KeyError
        If the template uses a placeholder that *values* does not fill (a generator bug).
    """
    text = template_text(name)
    missing = sorted({m.group(1) for m in _PLACEHOLDER.finditer(text)} - set(values))
    if missing:
        raise KeyError(f"template {name}: no value for {', '.join(missing)}")
    return _PLACEHOLDER.sub(lambda m: str(values[m.group(1)]), text)


def casadi_module(name: str, functions, *, prefix: str) -> CModule:
    """Named CasADi Functions as one generated module (CasADi's ``CodeGenerator``): a header
    ``<prefix>_<name>.h`` with each function's ``<fn>``, ``<fn>_work`` (work-array sizes) and
    ``<fn>_sparsity_*`` entry points and one source, static memory only (the caller passes the work
    arrays). The numbers are ``<prefix>_real`` when compiled with the library's precision macro.

    Parameters
    ----------
    name : str
        Module name (C identifier), e.g. ``"estimator"``.
    functions : iterable of casadi.Function
        The Functions, each with its own name (dynamics, discretisation, sensor model, Jacobians).
    prefix : str
        The library's prefix.
    """
    import casadi as ca  # heavy: only an export with a CasADi module needs it

    prefix, name = c_identifier(prefix), c_identifier(name, what="module name")
    stem = f"{prefix}_{name}"
    gen = ca.CodeGenerator(f"{stem}.c", {"with_header": True, "prefix": f"{stem}_", "casadi_real": "double",
                                         "casadi_int": "long long int", "with_mem": False, "mex": False,
                                         "verbose": False})
    for fn in functions:
        gen.add(fn)
    source, header = gen.dump(), gen.dump_header() if hasattr(gen, "dump_header") else ""
    return CModule(name, headers={f"{stem}.h": header} if header else {}, sources={f"{stem}.c": source})
