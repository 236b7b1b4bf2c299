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
import tempfile
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path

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
    """Named CasADi Functions as one generated module of a library (CasADi's ``CodeGenerator``).

    The module is a header ``<prefix>_<name>.h`` with, for every Function ``fn``, the entry point
    ``fn(arg, res, iw, w, mem)``, its work-array sizes ``fn_SZ_ARG``, ``fn_SZ_RES``, ``fn_SZ_IW``,
    ``fn_SZ_W`` (the caller declares them statically: nothing is allocated) and its sparsity
    patterns, and one source. Numbers are ``double``, or ``float`` when the library is built in single
    precision. CasADi's generated code leaves some parameters unused; its source turns that one
    warning off, so the library still builds with ``-Wall -Wextra -Werror``. This is the route for a
    model or an estimator in C: the dynamics, their discretisation, the sensor models and their
    Jacobians, each a named Function.

    Parameters
    ----------
    name : str
        Module name (C identifier), e.g. ``"estimator"``.
    functions : iterable of casadi.Function
        The Functions; each one's name must start with ``<prefix>_`` (the library's namespace).
    prefix : str
        The library's prefix.

    Raises
    ------
    ParameterError
        For a name that is not a C identifier or a Function outside the prefix's namespace.
    """
    import casadi as ca  # heavy: only an export with a CasADi module needs it

    prefix, name = c_identifier(prefix), c_identifier(name, what="module name")
    stem = f"{prefix}_{name}"
    gen = ca.CodeGenerator(f"{stem}.c", {"with_header": True, "prefix": f"{stem}_", "casadi_real": "double",
                                         "casadi_int": "int", "verbose": False})
    for fn in functions:
        if not fn.name().startswith(f"{prefix}_"):
            raise ParameterError(f"CasADi Function {fn.name()!r} must be named {prefix}_<what> (the library's prefix), "
                                 f"e.g. {prefix}_{fn.name()}")
        gen.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(f"{tmp}/")
        source = (Path(tmp) / f"{stem}.c").read_text()
        header = (Path(tmp) / f"{stem}.h").read_text()
    real = f"#ifdef {prefix.upper()}_SINGLE_PRECISION\n#define casadi_real float\n#endif\n"
    note = f"/* %s -- generated by CasADi {ca.__version__} for the library {prefix}; do not edit. */\n"
    quiet = "#if defined(__GNUC__)\n#pragma GCC diagnostic ignored \"-Wunused-parameter\"\n#endif\n"
    return CModule(name, headers={f"{stem}.h": note % f"{stem}.h" + real + header},
                   sources={f"{stem}.c": note % f"{stem}.c" + real + quiet + source})
