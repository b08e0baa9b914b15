"""A substrate profile ``eta(x, t)`` held as a CasADi expression.

The profile is symbolic so that its slope and curvature are exact derivatives
and its Galerkin projection can be built once as a ``casadi.Function`` of
time.  Profiles come from the thesis's scenarios (:meth:`Profile.valley`,
eq 4.14's :meth:`Profile.valley_sin`) or from a user expression parsed by a
whitelist parser (no ``eval``).
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mbopt._validate import real
from mbopt.errors import ConfigError

__all__ = ["Profile", "parse_expression"]

_X = ca.SX.sym("x")
_T = ca.SX.sym("t")

_FUNCS: dict[str, Any] = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "exp": ca.exp, "log": ca.log,
    "sqrt": ca.sqrt, "tanh": ca.tanh, "sinh": ca.sinh, "cosh": ca.cosh,
    "atan": ca.atan, "abs": ca.fabs,
}
_CONSTS = {"pi": math.pi, "e": math.e}


#: Bounds on profile expressions: they come from users' files and the command line.
MAX_EXPRESSION_CHARS = 2000
MAX_EXPRESSION_NODES = 500
MAX_EXPRESSION_DEPTH = 40
MAX_LITERAL = 1e12
MAX_EXPONENT = 100.0


def _short(text: str) -> str:
    return repr(text if len(text) <= 60 else text[:57] + "...")


def _depth(node: ast.AST) -> int:
    """Nesting depth of a syntax tree, without recursion."""
    best, stack = 0, [(node, 1)]
    while stack:
        n, d = stack.pop()
        best = max(best, d)
        stack.extend((c, d + 1) for c in ast.iter_child_nodes(n))
    return best


def _power(a: Any, b: Any) -> Any:
    """``a ** b`` with a numeric exponent bounded by :data:`MAX_EXPONENT`."""
    if isinstance(b, float) and abs(b) > MAX_EXPONENT:
        raise ConfigError(f"exponent {b:g} in the profile expression exceeds "
                          f"{MAX_EXPONENT:g} in magnitude")
    if isinstance(a, float) and isinstance(b, float):
        try:
            v = a ** b
        except (OverflowError, ZeroDivisionError):
            raise ConfigError(f"{a:g}**{b:g} in the profile expression is not a finite "
                              "number") from None
        if isinstance(v, complex) or not math.isfinite(v) or abs(v) > MAX_LITERAL:
            raise ConfigError(f"{a:g}**{b:g} in the profile expression is not a finite "
                              f"number below {MAX_LITERAL:g}")
        return v
    return a ** b


#: Points of [0, 1] (ends included) at which a shape or load pattern must be finite.
UNIT_GRID = np.linspace(0.0, 1.0, 1001)


def check_finite_on_unit_interval(fun: ca.Function, what: str) -> None:
    """Refuse a function of ``x`` whose outputs are not finite on ``[0, 1]``.

    Every output of ``fun(x)`` is evaluated at :data:`UNIT_GRID` (1001 points, the ends
    and x = 1/2 among them), so ``1/x``, ``sqrt(0.5 - x)`` or ``log(x)`` are refused
    before a model is built from them.

    Parameters
    ----------
    fun : casadi.Function
        One scalar input ``x``; any number of outputs (the function and its
        derivatives).
    what : str
        The input's name for the message, e.g. ``"reference.shape 'x**2'"``.

    Raises
    ------
    ConfigError
        Naming the input and the first point where it is not finite.
    """
    res: Any = fun.map(UNIT_GRID.size)(UNIT_GRID[None, :])
    outs = list(res) if isinstance(res, (list, tuple)) else [res]
    for k, v in enumerate(outs):
        vals = np.asarray(v, dtype=float).ravel()
        bad = np.flatnonzero(~np.isfinite(vals))
        if bad.size:
            which = "" if k == 0 else f" (its derivative of order {k})"
            raise ConfigError(f"{what}{which} is not finite on [0, 1]: at x = "
                              f"{UNIT_GRID[bad[0] % UNIT_GRID.size]:g} it is "
                              f"{vals[bad[0]]}")


def parse_expression(text: str, *, symbols: dict[str, ca.SX] | None = None) -> ca.SX:
    """Parse ``text`` (in ``x`` and ``t``) into a CasADi SX expression.

    Allowed: numbers, ``x``, ``t``, ``pi``, ``e``, ``+ - * / **``, unary minus,
    and the functions sin, cos, tan, exp, log, sqrt, tanh, sinh, cosh, atan, abs.

    Parameters
    ----------
    text : str
        The expression, for example ``"0.1*(x**2 - x)*sin(t/2)"``.
    symbols : dict, optional
        Variable names and their symbols, replacing the default ``x`` and ``t``.

    Returns
    -------
    casadi.SX
        The expression in the module's symbols ``x`` and ``t``.

    Raises
    ------
    ConfigError
        If the text is not a valid expression of that grammar.
    """
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"profile expression must be a non-empty string, got {text!r}")
    if len(text) > MAX_EXPRESSION_CHARS:
        raise ConfigError(f"profile expression must have at most {MAX_EXPRESSION_CHARS} "
                          f"characters, got {len(text)}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, RecursionError, MemoryError) as exc:
        why = exc.msg if isinstance(exc, SyntaxError) else "nested too deeply"
        raise ConfigError(f"profile expression {_short(text)} is not valid: {why}") from None
    nodes = sum(1 for _ in ast.walk(tree))
    if nodes > MAX_EXPRESSION_NODES:
        raise ConfigError(f"profile expression has {nodes} terms; at most "
                          f"{MAX_EXPRESSION_NODES} are accepted")
    depth = _depth(tree)
    if depth > MAX_EXPRESSION_DEPTH:
        raise ConfigError(f"profile expression is nested {depth} deep; at most "
                          f"{MAX_EXPRESSION_DEPTH} levels are accepted")

    names = {"x": _X, "t": _T} if symbols is None else dict(symbols)

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            v = float(node.value) if abs(node.value) < 1e300 else math.inf
            if not abs(v) <= MAX_LITERAL:
                raise ConfigError(f"number {_short(str(node.value))} in the profile expression "
                                  f"exceeds {MAX_LITERAL:g} in magnitude")
            return v
        if isinstance(node, ast.Name):
            if node.id in names:
                return names[node.id]
            if node.id in _CONSTS:
                return _CONSTS[node.id]
            raise ConfigError(f"unknown name {node.id!r} in expression {text!r}; use "
                              f"{', '.join(names)}, pi, e")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp):
            a, b = ev(node.left), ev(node.right)
            ops = {ast.Add: lambda: a + b, ast.Sub: lambda: a - b, ast.Mult: lambda: a * b,
                   ast.Div: lambda: a / b, ast.Pow: lambda: _power(a, b)}
            for k, fn in ops.items():
                if isinstance(node.op, k):
                    return fn()
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in _FUNCS and len(node.args) == 1 and not node.keywords:
            return _FUNCS[node.func.id](ev(node.args[0]))
        raise ConfigError(f"unsupported construct {ast.dump(node)[:40]}... in profile "
                          f"expression {text!r}")

    out = ev(tree)
    return ca.SX(out) if not isinstance(out, ca.SX) else out


@dataclass(frozen=True)
class Profile:
    """Substrate profile ``eta(x, t)`` with exact slope and curvature.

    Parameters
    ----------
    expression : casadi.SX or str
        Expression in the symbols ``Profile.x`` and ``Profile.t`` (or text for
        :func:`parse_expression`).
    name : str
        Label used in results and plots.

    Attributes
    ----------
    time_varying : bool
        Computed: whether the expression depends on ``t``.

    Examples
    --------
    >>> p = Profile.valley(amplitude=0.1)
    >>> float(p.eta(0.5, 0.0)[0])
    -0.025
    """

    expression: Any
    name: str = "custom"
    time_varying: bool = field(init=False)
    _fun: ca.Function = field(init=False, repr=False, compare=False)

    x = _X
    t = _T

    def __post_init__(self) -> None:
        expr = self.expression
        if isinstance(expr, str):
            expr = parse_expression(expr)
        if isinstance(expr, (int, float)):
            expr = ca.SX(float(expr))
        if not isinstance(expr, ca.SX) or expr.shape != (1, 1):
            raise ConfigError(f"profile expression must be a scalar casadi.SX in "
                              f"Profile.x and Profile.t, got {type(expr).__name__}")
        free = {s.name() for s in ca.symvar(expr)}
        if not free <= {"x", "t"}:
            raise ConfigError(f"profile may depend on x and t only, found {sorted(free)}")
        ex = ca.jacobian(expr, _X)
        exx = ca.jacobian(ex, _X)
        fun = ca.Function("eta", [_X, _T], [expr, ex, exx], ["x", "t"],
                          ["eta", "eta_x", "eta_xx"])
        object.__setattr__(self, "expression", expr)
        object.__setattr__(self, "time_varying", ca.depends_on(expr, _T))
        object.__setattr__(self, "_fun", fun)
        # evaluate once to catch profiles that cannot be evaluated (log(x) at 0 ...)
        xs = np.linspace(0.0, 1.0, 11)
        for tt in (0.0, 1.0):
            vals = self.evaluate(xs, tt)
            if not all(np.all(np.isfinite(v)) for v in vals):
                raise ConfigError(f"profile {self.name!r} is not finite on [0, 1] at t = "
                                  f"{tt:g}")

    @classmethod
    def valley(cls, *, amplitude: float = 0.1) -> Profile:
        """Time-invariant valley ``eta = amplitude (x^2 - x)`` of chapter 4.

        Parameters
        ----------
        amplitude : float
            Curvature scale (thesis: 0.1).

        Returns
        -------
        Profile
            The profile.
        """
        a = real("amplitude", amplitude)
        return cls(a * (_X**2 - _X), name="valley")

    @classmethod
    def valley_sin(cls, *, amplitude: float = 0.1, frequency: float = 0.5) -> Profile:
        """Time-varying valley of eq 4.14: ``amplitude (x^2 - x) sin(frequency t)``.

        Parameters
        ----------
        amplitude : float
            Curvature scale (thesis: 0.1).
        frequency : float
            Nondimensional angular frequency (thesis: 1/2).

        Returns
        -------
        Profile
            The profile.
        """
        a = real("amplitude", amplitude)
        f = real("frequency", frequency)
        return cls(a * (_X**2 - _X) * ca.sin(f * _T), name="valley_sin")

    @property
    def function(self) -> ca.Function:
        """``casadi.Function`` ``(x, t) -> (eta, eta_x, eta_xx)``."""
        return self._fun

    def evaluate(self, x: ArrayLike, t: float) -> tuple[NDArray[np.float64], ...]:
        """Numerical ``(eta, eta_x, eta_xx)`` at positions ``x`` and time ``t``.

        Parameters
        ----------
        x : array_like
            Positions.
        t : float
            Time.

        Returns
        -------
        tuple of ndarray
            ``eta``, its slope and its curvature, each of shape ``(len(x),)``.
        """
        xa = np.atleast_1d(np.asarray(x, dtype=float))
        out = self._fun(xa[None, :], float(t))
        return tuple(np.asarray(o).ravel() for o in out)

    def eta(self, x: ArrayLike, t: float) -> NDArray[np.float64]:
        """Profile values ``eta(x, t)``.

        Parameters
        ----------
        x : array_like
            Positions.
        t : float
            Time.

        Returns
        -------
        ndarray
            ``eta`` at ``x``.
        """
        return self.evaluate(x, t)[0]
