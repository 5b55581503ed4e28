"""A tuning's outputs: ``best.toml``, ``trials.parquet``, ``summary.json``, the
convergence figure, the Pareto front (tracking against force transparency, where the
objective has both parts), ``report.md`` and ``report.html``.

The tuned values are always reported as tuned, beside the scenarios' own values (the
paper's Table 3 in the ``paper/*`` scenarios), on every metric; the reproduction
(``smcspo reproduce``) is not changed by a tuning.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from smcspo.io import write_figure, write_json, write_table, write_text
from smcspo.paper import JOINTS, TABLE4
from smcspo.sweep.worker import STATUS_OK
from smcspo.tune.objective import combine

#: Half of Table 4's maximum errors [deg]: the tuning target of issue 16, per free-motion
#: scenario of the paper (the joint it moves).
TARGET_SCENARIOS = {"paper/end-effector": "end_effector", "paper/link2": "link2",
                    "paper/base": "base"}
TARGET_FRACTION = 0.5
#: The contact estimate's target: RMS error over contact at most 5 % of the peak.
CONTACT_TARGET_PCT = 5.0
#: Metrics compared, default against tuned, for each joint that moved or touched.
COMPARED = ("max_abs_error_deg", "rms_error_deg", "rms_tau_e_error_contact_pct",
            "max_abs_tau_e_error_contact_pct", "transparency_rms_error_pct")


def field_value(sc, key: str) -> Any:
    """The value of a dotted override key in a validated scenario (a list for a
    per-joint field; ``None`` where the scenario has none, e.g. ``lambda_d`` of explicit
    observer gains)."""
    obj: Any = sc
    for part in key.split("."):
        if obj is None:
            return None
        obj = obj[int(part)] if part.isdecimal() else getattr(obj, part, None)
    return list(obj) if isinstance(obj, tuple) else obj


def _fmt(v: Any, spec: str = ".4g") -> str:
    if v is None:
        return "-"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x, spec) for x in v) + "]"
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:{spec}}"
    return str(v)


def trials_table(tuner, study) -> pd.DataFrame:
    """One row per trial told (complete) or failed: ``trial``, ``state``, the tuned
    values under their dotted names, ``objective``, ``feasible``, the terms, parts and
    violations, ``infeasible_reason`` and ``wall_s``."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        if t.state.name not in ("COMPLETE", "FAIL"):
            continue
        row = {"trial": t.number, "state": t.state.name.lower()}
        row.update({k: t.params.get(k, math.nan) for k in tuner.spec.tune})
        attrs = {k: v for k, v in t.user_attrs.items() if k != "constraint"}
        row["objective"] = attrs.pop("objective", math.nan)
        row["feasible"] = bool(attrs.pop("feasible", False))
        row.update(attrs)
        rows.append(row)
    df = pd.DataFrame(rows)
    if not len(df):
        return pd.DataFrame(columns=["trial", "state", *tuner.spec.tune, "objective", "feasible"])
    df["objective"] = df["objective"].astype(float)
    return df.sort_values("trial").reset_index(drop=True)


def best_row(trials: pd.DataFrame) -> pd.Series | None:
    ok = trials[(trials["state"] == "complete") & trials["feasible"]
                & np.isfinite(trials["objective"].to_numpy(float))]
    if not len(ok):
        return None
    return ok.sort_values(["objective", "trial"]).iloc[0]


def _comparison(tuner, default_runs, best_runs) -> list[dict[str, Any]]:
    """Rows ``scenario, metric, default median/worst, tuned median/worst`` over the
    draws, for each joint that moved or touched in the scenario."""
    rows = []
    for s in tuner.spec.scenarios:
        d = default_runs[(default_runs["scenario"] == s) & (default_runs["status"] == STATUS_OK)]
        b = best_runs[(best_runs["scenario"] == s) & (best_runs["status"] == STATUS_OK)]
        for j in JOINTS:
            moved = f"{j}.max_abs_theta_m_deg"
            touched = f"{j}.contact_s"
            if not any(c in d and np.nanmax(d[c].to_numpy(float), initial=0.0) > (1.0 if c == moved else 0.0)
                       for c in (moved, touched)):
                continue
            for m in COMPARED:
                col = f"{j}.{m}"
                if col not in d or not np.isfinite(d[col].to_numpy(float)).any():
                    continue
                rows.append({"scenario": s, "metric": col,
                             "default_median": combine(d[col], "p50"),
                             "default_worst": combine(d[col], "max"),
                             "tuned_median": combine(b[col], "p50") if col in b else math.nan,
                             "tuned_worst": combine(b[col], "max") if col in b else math.nan})
    return rows


def _targets(tuner, runs) -> list[dict[str, Any]]:
    """The issue's targets on a trial's runs: per paper free-motion scenario the worst
    max error over the draws against half of Table 4, per contact scenario the worst
    contact estimate RMS against 5 %."""
    out = []
    if runs is None:
        return out
    ok = runs[runs["status"] == STATUS_OK]
    for s in tuner.spec.scenarios:
        name = tuner.scenarios[s].name
        r = ok[ok["scenario"] == s]
        if name in TARGET_SCENARIOS:
            j = TARGET_SCENARIOS[name]
            target = TARGET_FRACTION * TABLE4[j].max_error_deg
            worst = combine(r[f"{j}.max_abs_error_deg"], "max") if len(r) else math.nan
            out.append({"scenario": s, "metric": f"{j}.max_abs_error_deg", "over": "max",
                        "value": worst, "target": target, "met": bool(worst <= target)})
        for j in JOINTS:
            col = f"{j}.rms_tau_e_error_contact_pct"
            if col in r and np.isfinite(r[col].to_numpy(float)).any() and name.endswith("contact"):
                worst = combine(r[col], "max")
                out.append({"scenario": s, "metric": col, "over": "max", "value": worst,
                            "target": CONTACT_TARGET_PCT, "met": bool(worst <= CONTACT_TARGET_PCT)})
    return out


def summarize(tuner, study, default: dict[str, Any] | None,
              trials: pd.DataFrame | None = None) -> dict[str, Any]:
    """``summary.json``: ``best_objective``, ``default_objective`` (the same objective with
    the scenarios' own values), ``best`` (the tuned values), and what goes with them."""
    spec = tuner.spec
    trials = trials_table(tuner, study) if trials is None else trials
    best = best_row(trials)
    first = tuner.own
    complete = trials[trials["state"] == "complete"] if len(trials) else trials
    out: dict[str, Any] = {
        "name": spec.name, "file": spec.file, "label": "tuned (smcspo tune), not the paper's gains",
        "scenarios": list(spec.scenarios), "draws": spec.draws, "seed": spec.seed,
        "trials": int(len(complete)), "trials_asked": spec.trials,
        "feasible_trials": int(complete["feasible"].sum()) if len(complete) else 0,
        "objective": [{"metric": t.metric, "weight": t.weight, "over": t.over,
                       "scenarios": list(t.scenarios) or list(spec.scenarios)}
                      for t in spec.objective],
        "default_objective": None if default is None else default["objective"],
        "default_feasible": None if default is None else default["feasible"],
        "default_infeasible_reason": None if default is None else default["infeasible_reason"],
        "best_objective": None if best is None else float(best["objective"]),
        "best_trial": None if best is None else int(best["trial"]),
        "best": None if best is None else {k: float(best[k]) for k in spec.tune},
        "defaults": {k: field_value(first, k) for k in spec.tune},
        "bounds": {k: {"low": b.low, "high": b.high, "scale": b.scale} for k, b in spec.tune.items()},
        **tuner.stats,
    }
    if default is not None and best is not None:
        out["terms"] = {t.metric: {"default": default.get(f"term.{t.metric}"),
                                   "best": float(best[f"term.{t.metric}"])}
                        for t in spec.objective}
        best_runs = tuner.trial_runs(int(best["trial"]))
        default_runs = tuner.trial_runs(None)
        if best_runs is not None and default_runs is not None:
            out["comparison"] = _comparison(tuner, default_runs, best_runs)
            out["targets"] = {"default": _targets(tuner, default_runs),
                              "tuned": _targets(tuner, best_runs)}
    return out


def best_toml(summary: dict[str, Any], command: str, fixed: dict[str, Any] | None = None) -> str:
    """``best.toml``: the spec's ``[set]`` (``fixed``) and the tuned values as an override
    file of dotted keys (per-joint indices folded into a key that sets their field,
    :func:`smcspo.tune.spec.fold_indices`), with a header saying what it is."""
    import tomli_w

    from smcspo.tune.spec import fold_indices

    head = (f"# Tuned by `{command}` (smcspo tune), trial {summary['best_trial']}: objective "
            f"{summary['best_objective']:.6g} against {_fmt(summary['default_objective'], '.6g')} "
            "with the scenarios' own values.\n# These are TUNED values, not the paper's "
            "Table 3. Use them with --overrides FILE on simulate, reproduce or sweep.\n"
            + ("# The spec's [set] keys come first: the runs were made with them.\n"
               if fixed else ""))
    return head + tomli_w.dumps(fold_indices({**(fixed or {}), **summary["best"]}))


def convergence_figure(trials: pd.DataFrame, default_objective: float | None):
    from smcspo.analysis.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    done = trials[trials["state"] == "complete"]
    obj = done["objective"].to_numpy(float)
    feas = done["feasible"].to_numpy(bool) & np.isfinite(obj)
    ax.plot(done["trial"][feas], obj[feas], ".", color="C0", label="feasible trial")
    inf = ~feas
    if inf.any():
        finite = np.isfinite(obj)
        ax.plot(done["trial"][inf & finite], obj[inf & finite], "x", color="red", ms=5,
                label="infeasible (diverged, end stop or margin)")
        # infeasible trials without a finite objective: a rug along the bottom
        n_nf = int((inf & ~finite).sum())
        if n_nf:
            ax.plot(done["trial"][inf & ~finite], np.zeros(n_nf), "|", color="red", ms=12,
                    transform=ax.get_xaxis_transform(), label="infeasible, no objective")
    best = np.minimum.accumulate(np.where(feas, obj, np.inf))
    ok = np.isfinite(best)
    ax.step(done["trial"][ok], best[ok], where="post", color="k", label="best so far")
    if default_objective is not None and math.isfinite(default_objective):
        ax.axhline(default_objective, color="C1", ls="--", label="scenarios' own values")
    if feas.any() and (obj[feas] > 0).all() and obj[feas].max() / obj[feas].min() > 20:
        ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the points not dominated in minimising both ``x`` and ``y``, by ``x``."""
    order = np.lexsort((y, x))
    front, best_y = [], math.inf
    for i in order:
        if y[i] < best_y:
            front.append(i)
            best_y = y[i]
    return np.asarray(front, int)


def pareto_figure(trials: pd.DataFrame, default: dict[str, Any] | None, best: pd.Series | None):
    from smcspo.analysis.plots import pyplot

    plt = pyplot()
    ok = trials[(trials["state"] == "complete") & trials["feasible"]]
    x = ok["part.tracking"].to_numpy(float)
    y = ok["part.force"].to_numpy(float)
    fig, ax = plt.subplots(figsize=(5.4, 4.2))
    ax.plot(x, y, ".", color="C0", alpha=0.5, label="feasible trial")
    if len(ok):
        f = pareto_front(x, y)
        ax.plot(x[f], y[f], "-o", color="k", ms=4, label="Pareto front")
    if best is not None:
        ax.plot(best["part.tracking"], best["part.force"], "*", color="C2", ms=12, label="best")
    if default is not None and default.get("part.tracking") is not None:
        ax.plot(default["part.tracking"], default["part.force"], "s", color="C1",
                label="scenarios' own values")
    for v, set_scale in ((x, ax.set_xscale), (y, ax.set_yscale)):
        if len(v) and (v > 0).all() and v.max() / v.min() > 20:
            set_scale("log")  # a wide spread: the front near the origin stays legible
    ax.set_xlabel("tracking part of the objective (weighted)")
    ax.set_ylabel("force part of the objective (weighted)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def _half_table4() -> str:
    return " / ".join(f"{TARGET_FRACTION * TABLE4[j].max_error_deg:g}"
                      for j in ("end_effector", "link2", "base"))


def report_markdown(s: dict[str, Any]) -> str:
    L = [f"# Tuning `{s['name']}`", "",
         "**Tuned gains** found by `smcspo tune` (Optuna TPE), shown beside the scenarios' own "
         "values (the paper's Table 3 in the `paper/*` scenarios). The reproduction of the "
         "paper (`smcspo reproduce`) keeps Table 3; these values are not a result of the paper.",
         "",
         f"- scenarios: {', '.join(f'`{x}`' for x in s['scenarios'])}; {s['draws']} mismatch "
         f"draws each (the same draws in every trial), seed {s['seed']}",
         f"- trials: {s['trials']} done ({s['feasible_trials']} feasible) of {s['trials_asked']} asked"
         + (f"; {s['wall_time_s']:.0f} s this call on {s['workers']} worker(s)"
            if s.get("wall_time_s") is not None else ""),
         "- objective: " + " + ".join(f"{o['weight']:g} x {o['over']}({o['metric']})"
                                      for o in s["objective"]),
         f"- objective with the scenarios' own values: {_fmt(s['default_objective'])}"
         + ("" if s["default_feasible"] in (None, True)
            else f" (infeasible: {s['default_infeasible_reason']})"),
         f"- best tuned objective: {_fmt(s['best_objective'])}"
         + (f" (trial {s['best_trial']})" if s["best_trial"] is not None else
            " (no feasible trial: nothing to recommend)"),
         ""]
    if s["best"] is not None:
        L += ["## Tuned values", "", "| field | range | scale | scenario's own (Table 3) | tuned |",
              "|---|---|---|---|---|"]
        for k, v in s["best"].items():
            b = s["bounds"][k]
            L.append(f"| `{k}` | {b['low']:g} .. {b['high']:g} | {b['scale']} | "
                     f"{_fmt(s['defaults'][k])} | **{v:.4g}** (tuned) |")
        L += ["", "`best.toml` holds them as overrides: `smcspo simulate SCENARIO --overrides "
              "best.toml`.", ""]
    if s.get("terms"):
        L += ["## Objective terms", "", "| term | scenario's own | tuned |", "|---|---|---|"]
        for k, v in s["terms"].items():
            L.append(f"| `{k}` | {_fmt(v['default'])} | {_fmt(v['best'])} |")
        L.append("")
    if s.get("comparison"):
        L += ["## Every metric, over the draws", "",
              "Median and worst over the mismatch draws of each scenario, with the scenario's own "
              "values and with the tuned ones.", "",
              "| scenario | metric | own, median | own, worst | tuned, median | tuned, worst |",
              "|---|---|---|---|---|---|"]
        for r in s["comparison"]:
            L.append(f"| `{r['scenario']}` | `{r['metric']}` | {_fmt(r['default_median'])} | "
                     f"{_fmt(r['default_worst'])} | {_fmt(r['tuned_median'])} | "
                     f"{_fmt(r['tuned_worst'])} |")
        L.append("")
    if s.get("targets") and (s["targets"]["tuned"] or s["targets"]["default"]):
        L += ["## Targets (issue 16)", "",
              "Worst case over the draws: the max error at most half of Table 4's "
              f"({_half_table4()} deg for end effector / 2nd link / base), the contact "
              "estimate RMS at most 5 % of the peak.", "",
              "| scenario | metric | target | own | tuned | tuned meets it |", "|---|---|---|---|---|---|"]
        own = {(r["scenario"], r["metric"]): r for r in s["targets"]["default"]}
        for r in s["targets"]["tuned"]:
            d = own.get((r["scenario"], r["metric"]))
            L.append(f"| `{r['scenario']}` | `{r['metric']}` | {r['target']:.4g} | "
                     f"{_fmt(d['value']) if d else '-'} | {_fmt(r['value'])} | "
                     f"{'yes' if r['met'] else '**no**'} |")
        L.append("")
    L += ["## Figures", "", "![convergence](convergence.png)", ""]
    if s.get("pareto"):
        L += ["![Pareto front: tracking against force transparency](pareto.png)", ""]
    L += ["## Files", "", "`best.toml`, `trials.parquet` (one row per trial), `summary.json`, "
          "`runs/` (every run of every trial), `study.db` (the Optuna study; run the same "
          "command again to resume or to add trials), `figures/`.", ""]
    return "\n".join(L)


def write_outputs(tuner, study, default: dict[str, Any] | None) -> dict[str, Any]:
    """Write every output into the tuner's folder; returns ``summary.json``'s content."""
    from smcspo.experiments.report import report_html

    out = Path(tuner.out)
    trials = trials_table(tuner, study)
    write_table(out / "trials.parquet", trials)
    s = summarize(tuner, study, default, trials)
    images: dict[str, bytes] = {}
    if len(trials):
        p = write_figure(out / "figures" / "convergence.png",
                         convergence_figure(trials, s["default_objective"]))
        images["convergence.png"] = p.read_bytes()
        if {"tracking", "force"} <= set(tuner.spec.parts()) and "part.force" in trials:
            p = write_figure(out / "figures" / "pareto.png",
                             pareto_figure(trials, default, best_row(trials)))
            images["pareto.png"] = p.read_bytes()
            s["pareto"] = True
    if s["best"] is not None:
        write_text(out / "best.toml", best_toml(s, f"smcspo tune {tuner.spec.file}",
                                                dict(tuner.spec.fixed)))
    else:
        (out / "best.toml").unlink(missing_ok=True)
    write_json(out / "summary.json", s)
    md = report_markdown(s)
    write_text(out / "report.md", md.replace("](convergence.png)", "](figures/convergence.png)")
               .replace("](pareto.png)", "](figures/pareto.png)"))
    write_text(out / "report.html", report_html(md, images, title=f"smcspo tune {tuner.spec.name}"))
    return s
