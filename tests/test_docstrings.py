"""Docstrings of the public API: every parameter of every public function and method is documented
in its numpydoc ``Parameters`` section, and every one has a ``Returns`` (or ``Yields``) section.

Walks ``__all__`` of every vbikit module, as python-control's ``test_docstrings`` walks its own: a
function (or a public method of a class) whose signature has a parameter its docstring does not
name fails. Modules whose docstrings are still being completed (by the branches that own them) are
in ``ALLOWLIST``; a listed module that passes fails the test too, so the list can only shrink.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import pytest

import vbikit

SECTION = re.compile(r"^(\w[\w ]*)\n-{3,}$", re.M)
ITEM = re.compile(r"^(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?::.*)?$")

#: Modules with known gaps (parameters or Returns sections missing, as of issue 12): they belong to
#: other branches of the same issue, which complete them; remove a module here when it passes
#: (the test fails on a listed module that has no gap left). The other modules pass.
ALLOWLIST: dict[str, str] = {}  # empty: every module passes (a module added here must be made to pass)


def _modules():
    names = ["vbikit"] + [m.name for m in pkgutil.walk_packages(vbikit.__path__, "vbikit.")
                          if not m.name.rsplit(".", 1)[-1].startswith("_")]
    return [importlib.import_module(n) for n in sorted(names)]


def _sections(doc: str) -> dict[str, list[str]]:
    """numpydoc section title -> its lines (of the cleaned docstring)."""
    doc = inspect.cleandoc(doc or "")
    heads = list(SECTION.finditer(doc))
    out = {}
    for a, b in zip(heads, heads[1:] + [None]):
        out[a.group(1).strip()] = doc[a.end():b.start() if b else len(doc)].splitlines()
    return out


def _documented(lines: list[str]) -> set[str]:
    names = set()
    for line in lines:
        if line and not line[0].isspace():
            m = ITEM.match(line.strip())
            if m:
                names |= {n.strip().lstrip("*") for n in m.group(1).split(",")}
    return names


def _problems(func, qualname: str) -> list[str]:
    """What the docstring of ``func`` lacks: undocumented parameters, a missing Returns section."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return []
    params = [p.name for p in sig.parameters.values() if p.name not in ("self", "cls")]
    doc = inspect.getdoc(func)
    if not doc:
        return [f"{qualname}: no docstring"]
    sec = _sections(doc)
    out = []
    missing = [p for p in params if p not in _documented(sec.get("Parameters", []))]
    if missing:
        out.append(f"{qualname}: parameters not in its Parameters section: {', '.join(missing)}")
    if qualname.rsplit(".", 1)[-1] != "__init__" and "Returns" not in sec and "Yields" not in sec:
        out.append(f"{qualname}: no Returns section")
    return out


def _public_callables():
    """(qualified name, function) of every public function and public method in every ``__all__``."""
    seen = set()
    for mod in _modules():
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name, None)
            if obj is None or getattr(obj, "__module__", mod.__name__) != mod.__name__ or id(obj) in seen:
                continue  # re-exported names are checked in their own module
            seen.add(id(obj))
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if attr.startswith("_") or isinstance(member, property):
                        continue
                    if isinstance(member, (staticmethod, classmethod)):
                        member = member.__func__
                    if inspect.isfunction(member):
                        yield f"{mod.__name__}.{name}.{attr}", member
            elif callable(obj) and (inspect.isfunction(obj) or hasattr(obj, "py_func")):
                yield f"{mod.__name__}.{name}", getattr(obj, "py_func", obj)


def test_every_public_parameter_is_documented():
    problems = {}  # module -> its problems
    for qualname, func in _public_callables():
        problems.setdefault(func.__module__, []).extend(_problems(func, qualname))
    unexpected = [p for m, ps in problems.items() if m not in ALLOWLIST for p in ps]
    fixed = [m for m in ALLOWLIST if not problems.get(m)]
    assert not unexpected, "undocumented:\n" + "\n".join(unexpected)
    assert not fixed, "complete now, remove from ALLOWLIST: " + ", ".join(fixed)


def test_the_walk_finds_the_core_api():
    """The walk reaches the functions it must check (a test that checks nothing cannot fail)."""
    names = {q for q, _ in _public_callables()}
    for q in ("vbikit.simulate.run.simulate", "vbikit.simulate.plan.prepare", "vbikit.control.care",
              "vbikit.control.design_gains", "vbikit.control.LQR.feedback", "vbikit.simulate.kernels.run_blocks"):
        assert q in names, q
    assert len(names) > 60


def test_the_check_catches_an_undocumented_parameter():
    def f(a, b):
        """Do something.

        Parameters
        ----------
        a : float
            Documented.

        Returns
        -------
        None
        """

    assert _problems(f, "f") == ["f: parameters not in its Parameters section: b"]

    def g(a):
        """Do something.

        Parameters
        ----------
        a, c : float
        """

    assert _problems(g, "g") == ["g: no Returns section"]


@pytest.mark.parametrize("module", ["vbikit.simulate.grid", "vbikit.simulate.kernels", "vbikit.control"])
def test_doctests_of_core_functions(module):
    """The examples in the docstrings of the simulation and control modules run and print what they say."""
    import doctest

    mod = importlib.import_module(module)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in finder.find(mod, module) if t.examples]
    for t in tests:
        runner.run(t)
    res = runner.summarize(verbose=False)
    assert res.failed == 0
    if module != "vbikit.simulate.kernels":
        assert res.attempted >= 3, f"{module}: only {res.attempted} doctest examples"
