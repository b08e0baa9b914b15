# Study runner: the gain grid of Tables 4.2 and 4.3 is studies/ch4_grid.toml and the
# n-sweep of Table 4.4's setting is studies/ch4_convergence.toml (mbopt study run). This
# script stays a script because it prints each value beside the thesis's digit, repeats
# the grid under a second normalisation rule of the antisymmetric modes (a model option,
# not a key of the problem file), and Table 4.4's H1 columns compare two points (n with
# n - 2), which a table of independent points cannot hold. See docs/studies.md.
"""Chapter 4: Tables 4.2, 4.3 (gain grids) and 4.4 (convergence in n), regenerated.

Run ``python -m studies.ch4_tables [OUTDIR]``; writes ``table_4_2_4_3.md``,
``table_4_4.md`` and a resumable ``grid.jsonl`` to OUTDIR (default ``out/ch4``).

Settings (thesis section 4.7): alpha1 = 0.1, alpha2 = 1000, eta = 0.1 (x^2 - x),
alpha_w = alpha_psi = 10, omega* = omega_1 = 2.0705, n = 2, columns alpha3 in
{1, 10, 100}, rows alpha4 in {0, 20, 50} (REFERENCE.md: the printed header is
swapped), values at t = 50 from the exact discretisation, and the exact
equilibrium for comparison.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mbopt._progress import wrote
from mbopt.analysis.norms import field_of, h1_distance, shape_error
from mbopt.io.atomic import atomic_write_text
from mbopt.io.checkpoint import Checkpoint
from mbopt.models import ShapeTrackingModel
from mbopt.profiles import Profile
from mbopt.sim import simulate

ALPHA3 = (1.0, 10.0, 100.0)
ALPHA4 = (0.0, 20.0, 50.0)
THESIS_4_2 = np.array([[4.91, 1.85, 0.25], [5.95, 2.33, 0.84], [4.47, 2.68, 1.53]]) * 1e-3
THESIS_4_3 = np.array([[34.2, 23.7, 54.1], [37.2, 16.2, 49.8], [11.3, 6.4, 37.5]]) * 1e-2
THESIS_4_4 = {2: (1.7, None, None), 4: (1.7, 0.67, 3.1), 6: (1.7, 0.34, 1.4),
              8: (1.7, 0.23, 0.6)}


def gain_grid(*, damping: float = 10.0, antisymmetric: str = "end",
              checkpoint: Checkpoint | None = None) -> dict[str, np.ndarray]:
    """eps_w and eps_psi at t = 50 and at equilibrium over the thesis's gain grid.

    Parameters
    ----------
    damping : float
        alpha_w = alpha_psi.
    antisymmetric : str
        Normalisation rule of the antisymmetric modes (changes eps_psi, see docs).
    checkpoint : Checkpoint, optional
        Resumable log; finished grid points are skipped.

    Returns
    -------
    dict
        ``eps_w``, ``eps_psi``, ``eps_w_steady``, ``eps_psi_steady``, ``max_real``:
        3x3 arrays (rows alpha4, columns alpha3); NaN where unstable.
    """
    model = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=2, antisymmetric=antisymmetric)
    valley = Profile.valley(amplitude=0.1)
    t = np.linspace(0.0, 50.0, 1001)
    keys = ("eps_w", "eps_psi", "eps_w_steady", "eps_psi_steady", "max_real")
    out = {k: np.full((3, 3), np.nan) for k in keys}
    for i, a4 in enumerate(ALPHA4):
        for j, a3 in enumerate(ALPHA3):
            key = f"d={damping},rule={antisymmetric},a3={a3},a4={a4}"
            if checkpoint is not None and checkpoint.done(key):
                rec = checkpoint.get(key)
            else:
                p = model.parameters(alpha3=a3, alpha4=a4, alpha_w=damping, alpha_psi=damping)
                rec = {"max_real": float(model.eigenvalues(p)[0].real)}
                if model.is_stable(p):
                    r = simulate(model, valley, t, p=p)
                    q = model.steady_state(p, r.u[0])
                    ew, ep = model.tracking_errors(q, r.u[0])
                    rec.update(eps_w=float(r.eps_w[-1]), eps_psi=float(r.eps_psi[-1]),
                               eps_w_steady=float(ew), eps_psi_steady=float(ep))
                if checkpoint is not None:
                    checkpoint.record(key, rec)
            for k in keys:
                out[k][i, j] = rec.get(k, np.nan)
    return out


def convergence_table(ns: tuple[int, ...] = (2, 4, 6, 8)) -> dict[int, tuple[float, ...]]:
    """Table 4.4: 100 ||w_n - eta||_L2, 100 ||w_n - w_{n-2}||_H1, 100 ||psi_n - psi_{n-2}||_H1.

    Parameters
    ----------
    ns : tuple of int
        Mode counts (each compared with ``n - 2``).

    Returns
    -------
    dict
        ``n -> (L2, H1_w, H1_psi)`` (NaN where ``n - 2`` is not available).
    """
    valley = Profile.valley(amplitude=0.1)
    states = {}
    for n in sorted(set(ns) | {n - 2 for n in ns if n > 2}):
        m = ShapeTrackingModel(alpha1=0.1, alpha2=1000.0, n=n)
        p = m.parameters(alpha3=100.0, alpha4=1.0, alpha_w=10.0, alpha_psi=10.0)
        states[n] = (m, m.steady_state(p, m.loads(valley, [0.0])[0]))
    rows = {}
    for n in ns:
        m, q = states[n]
        l2 = 100 * shape_error(m, q, valley)
        if n - 2 in states:
            m0, q0 = states[n - 2]
            hw = 100 * h1_distance(field_of(m, q, "w"), field_of(m0, q0, "w"))
            hp = 100 * h1_distance(field_of(m, q, "psi"), field_of(m0, q0, "psi"))
        else:
            hw = hp = float("nan")
        rows[n] = (l2, hw, hp)
    return rows


def _fmt_grid(vals: np.ndarray, thesis: np.ndarray, scale: float) -> str:
    lines = ["| alpha4 \\ alpha3 | " + " | ".join(f"{a:g}" for a in ALPHA3) + " |",
             "|---|---|---|---|"]
    for i, a4 in enumerate(ALPHA4):
        cells = []
        for j in range(3):
            v = vals[i, j]
            mb = "unstable" if np.isnan(v) else f"{v / scale:.3f}"
            cells.append(f"{mb} (thesis {thesis[i, j] / scale:g})")
        lines.append(f"| {a4:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(outdir: str | Path = "out/ch4") -> dict[str, object]:
    """Regenerate Tables 4.2-4.4 and write them as Markdown.

    Parameters
    ----------
    outdir : str or Path
        Output folder (the grid log there makes the run resumable).

    Returns
    -------
    dict
        The computed grids and the convergence table.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    ck = Checkpoint(out / "grid.jsonl")
    res: dict[str, object] = {}
    text = ["# Tables 4.2 and 4.3 (mbopt, thesis in brackets)\n"]
    for rule in ("end", "psi_mid"):
        g = gain_grid(antisymmetric=rule, checkpoint=ck)
        res[f"grid_{rule}"] = g
        text.append(f"## antisymmetric rule `{rule}`: eps_w x 1e3 at t = 50\n")
        text.append(_fmt_grid(g["eps_w"], THESIS_4_2, 1e-3) + "\n")
        text.append(f"## antisymmetric rule `{rule}`: eps_psi x 1e2 at t = 50\n")
        text.append(_fmt_grid(g["eps_psi"], THESIS_4_3, 1e-2) + "\n")
    g3 = gain_grid(damping=3.0, checkpoint=ck)
    res["grid_damping3"] = g3
    text.append("## alpha_w = alpha_psi = 3: largest real part of the eigenvalues\n")
    text.append("\n".join(f"alpha4 = {a4:g}: " + ", ".join(
        f"alpha3={a3:g}: {g3['max_real'][i, j]:+.4f}" for j, a3 in enumerate(ALPHA3))
        for i, a4 in enumerate(ALPHA4)) + "\n")
    atomic_write_text(out / "table_4_2_4_3.md", "\n".join(text))
    conv = convergence_table()
    res["table_4_4"] = conv
    lines = ["| n | 100 L2(w_n - eta) | 100 H1(w_n - w_n-2) | 100 H1(psi_n - psi_n-2) |",
             "|---|---|---|---|"]
    for n, (l2, hw, hp) in conv.items():
        th = THESIS_4_4[n]
        lines.append(f"| {n} | {l2:.3f} ({th[0]}) | {hw:.3f} ({th[1]}) | {hp:.3f} ({th[2]}) |")
    atomic_write_text(out / "table_4_4.md", "\n".join(lines) + "\n")
    ck.close()
    wrote(out / "table_4_2_4_3.md", out / "table_4_4.md", ck.path)
    return res


if __name__ == "__main__":
    from mbopt._contract import run_main

    run_main(lambda argv: main(*argv))
