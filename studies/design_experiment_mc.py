"""Monte-Carlo check of a designed sensing experiment against the thesis's layout.

Run ``python -m studies.design_experiment_mc [OUTDIR] [--replicates 400]
[--specimen PH76]``.  For each arm the same noise seeds are simulated from the truth
and identified with :func:`mbopt.identification.identify` (Ipopt, 9 starts); the
arms are

* ``thesis``: sensors 0.5, 0.75, step on [0, 20), w and psi at 1 Hz to t = 100;
* ``designed``: the D-optimal sensors of ``mbopt design-experiment`` (2 sensors,
  the thesis's input), same sampling and the same absolute noise per channel;
* ``designed_own_noise``: the same layout with the noise relative to its own largest
  signal (what ``mbopt simulate-sensor --noise 0.04`` gives);
* ``designed_pulse``: the D-optimal sensors and pulse length (``input = "pulse"``).

The absolute noise of every arm but ``designed_own_noise`` is 4 % of the thesis
layout's largest signal per channel (its own relative noise, so the thesis arm is
the thesis's experiment).  Each replicate is logged as it finishes
(``mc.jsonl``, :class:`mbopt.io.checkpoint.Checkpoint`), so a rerun resumes;
progress goes to stderr.  The summary (``mc.json``) has, per arm, the median and the
2.5-97.5 % range of the estimates, their standard deviation and interquartile range,
the relative RMS error, the coverage of the 95 % Gauss-Newton intervals (binomial
standard error ``sqrt(0.95 * 0.05 / N)``), the share flagged weak, and the ratio of
the interquartile ranges to the thesis arm's with a bootstrap 95 % interval.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from mbopt._progress import wrote
from mbopt.errors import SolverError
from mbopt.identification import Experiment, Measurements, identify
from mbopt.identification.experiment_design import ExperimentDesign
from mbopt.identification.fisher import FisherModel, predicted_stderr
from mbopt.identification.problem import SensorProblem
from mbopt.io.atomic import atomic_write_text
from mbopt.io.checkpoint import Checkpoint
from mbopt.jobs.design_experiment import DesignSettings, run_design_experiment
from mbopt.jobs.design_experiment.run import designed_experiment

SPECIMENS = {"PH45": (0.68, 0.39, 2.14), "PH56": (0.56, 0.48, 5.54),
             "PH76": (0.80, 0.19, 3.76)}
NAMES = ("beta1", "beta2", "beta_mu")


def _data(fm: FisherModel, design: ExperimentDesign, truth: np.ndarray,
          sigma: dict[str, float], seed: int) -> Measurements:
    """Noisy samples of a design (rows by time, then sensor, as simulate-sensor)."""
    pred = fm.predictions(design, truth)
    rng = np.random.default_rng(seed)
    W = pred["w"] + sigma["w"] * rng.standard_normal(pred["w"].shape)
    P = pred["psi"] + sigma["psi"] * rng.standard_normal(pred["psi"].shape)
    xs = np.asarray(design.sensors)
    return Measurements(t=np.repeat(design.times, xs.size), x=np.tile(xs, design.samples),
                        w=W.ravel(), psi=P.ravel())


def arms(specimen: str) -> dict[str, dict[str, Any]]:
    """The experiments compared, each with its design and noise.

    Parameters
    ----------
    specimen : str
        Key of :data:`SPECIMENS` (the nominal point of the design and the truth).

    Returns
    -------
    dict
        ``arm -> {experiment, design, sigma, predicted_stderr}``.
    """
    truth = SPECIMENS[specimen]
    step = run_design_experiment(settings=DesignSettings(sensors=2, criterion="D",
                                                         nominal=truth))
    pulse = run_design_experiment(settings=DesignSettings(sensors=2, criterion="D",
                                                          nominal=truth, input="pulse",
                                                          input_step=5.0))
    sig = dict(step.baseline.sigma or ())
    own = replace(step.design, sigma=None)
    out = {"thesis": (step.experiment, step.baseline, None),
           "designed": (step.experiment, step.design, None),
           "designed_own_noise": (step.experiment, own, "own"),
           "designed_pulse": (designed_experiment(pulse), pulse.design, None)}
    res: dict[str, dict[str, Any]] = {}
    for name, (ex, des, kind) in out.items():
        des1 = ExperimentDesign.from_experiment(ex, sensors=des.sensors, input_step=1.0)
        fm = FisherModel(ex, des1)
        s = fm.sigmas(des1, np.asarray(truth)) if kind == "own" else sig
        d_abs = replace(des1, sigma=tuple(s.items()))
        res[name] = {"experiment": ex, "design": d_abs, "fisher": fm, "sigma": s,
                     "predicted_stderr": predicted_stderr(
                         fm.information(d_abs, np.asarray(truth))).tolist()}
    return res


def replicate(arm: dict[str, Any], truth: np.ndarray, seed: int,
              problem: SensorProblem | None) -> tuple[dict[str, Any], SensorProblem]:
    """Simulate and identify one replicate of an arm.

    Parameters
    ----------
    arm : dict
        One entry of :func:`arms`.
    truth : ndarray
        True parameters.
    seed : int
        Noise seed.
    problem : SensorProblem or None
        The arm's problem, reused across replicates (built on the first).

    Returns
    -------
    record, problem
        The JSON record and the (possibly new) problem.
    """
    d = _data(arm["fisher"], arm["design"], truth, arm["sigma"], seed)
    ex: Experiment = arm["experiment"]
    prob = SensorProblem(ex, d) if problem is None else problem.with_data(d)
    try:
        r = identify(ex, d, problem=prob)
    except SolverError as exc:  # a failed replicate is recorded, not fatal
        return {"failed": str(exc)}, prob
    return {"theta": r.theta.tolist(), "ci95": r.ci95.tolist(), "stderr": r.stderr.tolist(),
            "weak": not r.identifiable}, prob


def _iqr(a: np.ndarray) -> np.ndarray:
    q = np.percentile(a, [25, 75], axis=0)
    return np.asarray(q[1] - q[0])


def summarise(records: list[dict[str, Any]], truth: np.ndarray,
              ref: np.ndarray | None = None, seed: int = 0) -> dict[str, Any]:
    """Statistics of one arm's replicates.

    Parameters
    ----------
    records : list of dict
        Replicate records.
    truth : ndarray
        True parameters.
    ref : ndarray, optional
        The thesis arm's estimates, for the IQR ratio and its bootstrap interval.
    seed : int
        Bootstrap seed.

    Returns
    -------
    dict
        Per-parameter statistics.
    """
    ok = [r for r in records if "theta" in r]
    th = np.array([r["theta"] for r in ok])
    ci = np.array([r["ci95"] for r in ok])
    cover = np.mean((ci[:, :, 0] <= truth) & (ci[:, :, 1] >= truth), axis=0)
    out: dict[str, Any] = {
        "replicates": len(records), "failed": len(records) - len(ok),
        "median": np.median(th, axis=0).tolist(),
        "p2.5": np.percentile(th, 2.5, axis=0).tolist(),
        "p97.5": np.percentile(th, 97.5, axis=0).tolist(),
        "sd": th.std(axis=0, ddof=1).tolist(), "iqr": _iqr(th).tolist(),
        "rel_rmse": np.sqrt(np.mean(((th - truth) / truth) ** 2, axis=0)).tolist(),
        "gn_coverage": cover.tolist(),
        "binomial_se": float(np.sqrt(0.95 * 0.05 / max(len(ok), 1))),
        "weak_fraction": float(np.mean([r["weak"] for r in ok])),
    }
    if ref is not None:
        rng = np.random.default_rng(seed)
        ratios = []
        with np.errstate(divide="ignore", invalid="ignore"):
            for _ in range(2000):
                a = th[rng.integers(0, len(th), len(th))]
                b = ref[rng.integers(0, len(ref), len(ref))]
                ratios.append(_iqr(a) / _iqr(b))
        out["iqr_ratio_to_thesis"] = (_iqr(th) / _iqr(ref)).tolist()
        out["iqr_ratio_ci95"] = np.percentile(ratios, [2.5, 97.5], axis=0).T.tolist()
    return out


def layout_figure(path: Path, specimen: str) -> Path:
    """D-criterion over every pair of sensor positions, and over the pulse length.

    Parameters
    ----------
    path : Path
        PNG to write.
    specimen : str
        Nominal point.

    Returns
    -------
    Path
        The file.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mbopt.identification.design import criterion_value, relative_information
    from mbopt.io.atomic import save_figure

    nom = np.asarray(SPECIMENS[specimen])
    ex = Experiment(name="force")
    d = ExperimentDesign.from_experiment(ex)
    fm = FisherModel(ex, d)
    d = replace(d, sigma=tuple(fm.sigmas(d, nom).items()))
    xs = np.linspace(0.0, 1.0, 41)
    Z = np.full((xs.size, xs.size), np.nan)
    for i, a in enumerate(xs):
        for j, b in enumerate(xs):
            if b > a:
                F = fm.information(replace(d, sensors=(float(a), float(b))), nom)
                Z[j, i] = Z[i, j] = criterion_value(relative_information(F, nom), "D")
    lengths = np.arange(5, 101, 5)
    dv, se = [], []
    for n in lengths:
        dd = replace(d, sensors=(0.0, 1.0), levels=(1.0,) * int(n) + (0.0,) * (100 - int(n)))
        F = fm.information(dd, nom)
        dv.append(criterion_value(relative_information(F, nom), "D"))
        se.append(predicted_stderr(F) / nom)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
    im = ax[0].pcolormesh(xs, xs, Z, shading="nearest", cmap="viridis")
    fig.colorbar(im, ax=ax[0], label="log det F_rel")
    ax[0].plot([0.5], [0.75], "wo", label="thesis (0.5, 0.75)")
    ax[0].plot([0.0], [1.0], "r*", ms=12, clip_on=False, label="D-optimal (0, 1)")
    ax[0].set_xlabel("sensor 1 position x")
    ax[0].set_ylabel("sensor 2 position x")
    ax[0].set_title(f"{specimen}, force step on [0, 20), w and psi, 1 Hz to t = 100")
    ax[0].legend(loc="lower right", fontsize=8)
    sea = np.array(se)
    for k, name in enumerate(NAMES):
        ax[1].plot(lengths, 100 * sea[:, k], "o-", label=name)
    ax[1].axvline(20, color="grey", ls=":", label="thesis t_off = 20")
    ax[1].set_xlabel("pulse length t_off (sensors at 0 and 1)")
    ax[1].set_ylabel("predicted relative std. error [%]")
    ax[1].set_ylim(0, 60)
    ax[1].legend(fontsize=8)
    ax[1].set_title("the input's length")
    fig.tight_layout()
    out = save_figure(fig, path, dpi=110)
    plt.close(fig)
    return out


def mc_figure(path: Path, summary: dict[str, Any],
              recs: dict[str, list[dict[str, Any]]]) -> Path:
    """Box plots of the replicate estimates relative to the truth, per arm.

    Parameters
    ----------
    path : Path
        PNG to write.
    summary : dict
        Output of :func:`main`.
    recs : dict
        ``arm -> records``.

    Returns
    -------
    Path
        The file.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mbopt.io.atomic import save_figure

    truth = np.asarray(summary["truth"])
    names = list(recs)
    fig, ax = plt.subplots(1, 3, figsize=(11, 3.8))
    for k, pname in enumerate(NAMES):
        data = [np.array([r["theta"][k] for r in recs[a] if "theta" in r]) / truth[k]
                for a in names]
        ax[k].boxplot(data, whis=(2.5, 97.5), showfliers=False)
        ax[k].set_xticks(range(1, len(names) + 1), [a.replace("_", "\n") for a in names],
                         fontsize=7)
        ax[k].axhline(1.0, color="grey", ls=":")
        ax[k].set_yscale("log")
        ax[k].set_title(f"{pname} / truth (box: quartiles, whiskers 2.5-97.5 %)", fontsize=8)
    fig.suptitle(f"{summary['specimen']}: {len(recs['thesis'])} noise replicates per arm, "
                 "identified by mbopt identify", fontsize=9)
    fig.tight_layout()
    out = save_figure(fig, path, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the study and write ``mc.json``.

    Parameters
    ----------
    argv : list of str, optional
        ``[OUTDIR] [--replicates N] [--specimen NAME]``.

    Returns
    -------
    dict
        ``arm -> summary``, plus the predicted standard errors.
    """
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("outdir", nargs="?", default="out/design_mc")
    ap.add_argument("--replicates", type=int, default=400)
    ap.add_argument("--specimen", default="PH76", choices=sorted(SPECIMENS))
    args = ap.parse_args(argv)
    out = Path(args.outdir)
    truth = np.asarray(SPECIMENS[args.specimen])
    all_arms = arms(args.specimen)
    ck = Checkpoint(out / f"mc_{args.specimen}.jsonl")
    recs: dict[str, list[dict[str, Any]]] = {}
    t0 = time.perf_counter()
    done_new = 0
    total = args.replicates * len(all_arms)
    for name, arm in all_arms.items():
        prob = None
        recs[name] = []
        for k in range(args.replicates):
            key = f"{args.specimen}/{name}/seed={20_000 + k}"
            if not ck.done(key):
                rec, prob = replicate(arm, truth, 20_000 + k, prob)
                ck.record(key, rec)
                done_new += 1
            recs[name].append(ck.get(key))
            n = sum(len(v) for v in recs.values())
            if n % 25 == 0 or n == total:
                el = time.perf_counter() - t0
                eta = el / max(done_new, 1) * (total - n) if done_new else 0.0
                print(f"[{n}/{total}] {name} elapsed {el:.0f} s, eta {eta:.0f} s",
                      file=sys.stderr, flush=True)
    ref = np.array([r["theta"] for r in recs["thesis"] if "theta" in r])
    summary: dict[str, Any] = {"specimen": args.specimen, "truth": truth.tolist(),
                               "names": list(NAMES), "arms": {}}
    for name, arm in all_arms.items():
        s = summarise(recs[name], truth, None if name == "thesis" else ref)
        s["sensors"] = list(arm["design"].sensors)
        s["pulse"] = arm["design"].pulse()
        s["sigma"] = arm["sigma"]
        s["predicted_stderr"] = arm["predicted_stderr"]
        summary["arms"][name] = s
    ck.close()
    path = atomic_write_text(out / f"mc_{args.specimen}.json", json.dumps(summary, indent=1))
    figs = [mc_figure(out / f"design_mc_{args.specimen}.png", summary, recs),
            layout_figure(out / f"design_layout_{args.specimen}.png", args.specimen)]
    wrote(path, ck.path, *figs)
    return summary


if __name__ == "__main__":
    main()
