"""Every public name of the API has a numpydoc docstring (python-control's rule)."""

import importlib
import inspect
import pkgutil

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
