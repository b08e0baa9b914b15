"""Every public name of the API has a numpydoc docstring (python-control's rule)."""

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import mbopt

SKIP_MODULES = {"mbopt.__main__"}
CHECKED: list[str] = []


def _modules():
    for info in pkgutil.walk_packages(mbopt.__path__, "mbopt."):
        if info.name in SKIP_MODULES or info.name.split(".")[-1].startswith("_"):
            continue
        yield importlib.import_module(info.name)


def _public_members(mod):
    names = getattr(mod, "__all__", None)
    if names is None:
        names = [n for n in vars(mod) if not n.startswith("_")]
    for name in names:
        obj = getattr(mod, name)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and \
                getattr(obj, "__module__", "") == mod.__name__:
            yield name, obj


def _check_callable(qual, fn, problems):
    CHECKED.append(qual)
    doc = inspect.getdoc(fn) or ""
    if not doc.strip():
        problems.append(f"{qual}: no docstring")
        return
    sig = inspect.signature(fn)
    params = [p for p in sig.parameters.values() if p.name not in ("self", "cls")]
    if params and "Parameters\n----------" not in doc:
        problems.append(f"{qual}: no Parameters section")
    ret = sig.return_annotation
    if ret not in (inspect.Signature.empty, None, "None") and "Returns\n-------" not in doc \
            and "Yields\n------" not in doc and not isinstance(fn, property):
        problems.append(f"{qual}: no Returns section")


def test_public_api_documented():
    problems: list[str] = []
    for mod in _modules():
        if not (inspect.getdoc(mod) or "").strip():
            problems.append(f"{mod.__name__}: no module docstring")
        for name, obj in _public_members(mod):
            qual = f"{mod.__name__}.{name}"
            if inspect.isclass(obj):
                if not (inspect.getdoc(obj) or "").strip():
                    problems.append(f"{qual}: no docstring")
                for mname, meth in vars(obj).items():
                    if mname.startswith("_"):
                        continue
                    if isinstance(meth, (classmethod, staticmethod)):
                        meth = meth.__func__
                    if isinstance(meth, property):
                        if not (inspect.getdoc(meth) or "").strip():
                            problems.append(f"{qual}.{mname}: property without docstring")
                        continue
                    if inspect.isfunction(meth):
                        _check_callable(f"{qual}.{mname}", meth, problems)
            else:
                _check_callable(qual, obj, problems)
    assert not problems, "\n".join(problems)
    # the walk must actually reach the API (guards against a vacuous pass)
    assert len(CHECKED) > 40
    assert "mbopt.beam.modes.ModalBasis.W" in CHECKED
    assert "mbopt.models.shape_tracking.ShapeTrackingModel.steady_state" in CHECKED


# --------------------------------------------------------------------------------------
# Parameters checked one by one with numpydoc's validator: every parameter of a public
# callable is documented (PR01) and no documented parameter is invented (PR02).

#: Known gaps in files other work is editing at the moment; each entry is
#: ``qualified name -> the numpydoc codes it may still fail``. Remove an entry once its
#: docstring is fixed (the test fails on an entry that no longer fails, so the list
#: cannot go stale).
KNOWN_GAPS: dict[str, set[str]] = {}

PARAMETER_CODES = ("PR01", "PR02")
API_PAGE = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def _api_modules() -> list[str]:
    """The modules the API reference documents (its ``::: mbopt.x.y`` lines)."""
    return re.findall(r"^::: (mbopt[\w.]*)\s*$", API_PAGE.read_text(encoding="utf-8"), re.M)


def _callables(mod):
    """Qualified names of the public functions, classes and methods of a module."""
    for name, obj in _public_members(mod):
        qual = f"{mod.__name__}.{name}"
        # a Protocol's signature is typing's placeholder (*args, **kwargs): only its
        # methods are checked
        if not (inspect.isclass(obj) and getattr(obj, "_is_protocol", False)):
            yield qual
        if inspect.isclass(obj):
            for mname, meth in vars(obj).items():
                if mname.startswith("_"):
                    continue
                if isinstance(meth, (classmethod, staticmethod)):
                    meth = meth.__func__
                if inspect.isfunction(meth):
                    yield f"{qual}.{mname}"


def test_api_page_names_importable_modules():
    missing = []
    for name in _api_modules():
        try:
            importlib.import_module(name)
        except ImportError as exc:
            missing.append(f"{name}: {exc}")
    assert not missing, "docs/api.md names modules that do not import:\n" + "\n".join(missing)


def test_parameters_documented_one_by_one():
    from numpydoc.validate import validate

    checked: list[str] = []
    problems: list[str] = []
    seen_gaps: dict[str, set[str]] = {}
    for mod in _modules():
        for qual in _callables(mod):
            checked.append(qual)
            codes = {c: msg for c, msg in validate(qual)["errors"] if c in PARAMETER_CODES}
            allowed = KNOWN_GAPS.get(qual, set())
            seen_gaps.setdefault(qual, set()).update(set(codes) & allowed)
            problems += [f"{qual}: {c} {msg}" for c, msg in codes.items() if c not in allowed]
    stale = [f"{q}: {sorted(c - seen_gaps.get(q, set()))}" for q, c in KNOWN_GAPS.items()
             if c - seen_gaps.get(q, set())]
    assert not problems, "\n".join(problems)
    assert not stale, "KNOWN_GAPS entries that pass now; remove them:\n" + "\n".join(stale)
    # the walk covers every module of the API reference, and reaches into it
    walked = {q.rsplit(".", 1)[0] for q in checked} | {q.rsplit(".", 2)[0] for q in checked}
    api = [m for m in _api_modules() if any(
        getattr(o, "__module__", "") == m for _, o in _public_members(importlib.import_module(m)))]
    assert set(api) <= walked, sorted(set(api) - walked)
    assert len(checked) > 400
    assert "mbopt.beam.spectrum.ModalSpectrum" in checked
    assert "mbopt.ocp.ipopt.OcpSolver.solve" in checked
