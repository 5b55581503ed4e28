"""The reproduction report: ``report.md`` from the numbers of
:mod:`smcspo.experiments.metrics`, and ``report.html``, the same page self-contained.

Every sentence that states a result is built from the numbers of the run; the rest
states fixed facts of the method. Figures are referenced as ``figNN.png`` beside the
Markdown (:mod:`smcspo.experiments.figures`) and embedded in the HTML.
"""

from __future__ import annotations

import base64
import html
import re
from typing import Any, Callable

import numpy as np

from smcspo.analysis.plots import LABELS
from smcspo.experiments.figures import FIGURES
from smcspo.experiments.metrics import (
    CONTACT_GAP_S,
    CONTACT_TARGET_PCT,
    RETOUCH_MAX_FRACTION,
    RETOUCH_MAX_S,
)
from smcspo.experiments.plan import CONTACT, FREE_MOTION, PID_BANDWIDTH
from smcspo.paper import PAPER_ROW_ORDER, TABLE3, TABLE4, Departure, departure_sentence

__all__ = ["departure_text", "referenced_figures", "report_html", "report_markdown"]

#: A Markdown image, ``![alt](file)``.
_IMAGE = re.compile(r"!\[(.*?)\]\((.*?)\)")
#: The page's style: tables wrap their cells and scroll sideways inside their own box
#: when they still do not fit, so that the page never does; the contents box; MathML
#: in the text's size.
_STYLE = (
    "body{font-family:system-ui,sans-serif;max-width:72em;margin:2em auto;padding:0 1.5em;"
    "line-height:1.45;color:#1a1a1a}"
    ".table-wrap{overflow-x:auto;max-width:100%;margin:0.8em 0}"
    "table{border-collapse:collapse;font-size:0.85em}"
    "td,th{border:1px solid #bbb;padding:3px 7px;vertical-align:top;overflow-wrap:break-word}"
    "th{background:#f0f3f6;text-align:left;font-weight:600;min-width:5em;max-width:14em;hyphens:auto}"
    "td:first-child{white-space:nowrap}"
    "tbody tr:nth-child(even){background:#fafbfc}"
    "img{max-width:100%;height:auto}code{background:#eef;padding:0 2px;overflow-wrap:anywhere}"
    "nav.toc{border:1px solid #ccd;background:#f7f8fb;padding:0.4em 1.2em;margin:1em 0}"
    "nav.toc ul{margin:0.2em 0;padding-left:1.2em}nav.toc>div>ul{columns:2 24em}"
    "math{font-size:1.08em}math[display=block]{margin:0.6em 0;overflow-x:auto;max-width:100%}"
    ".summary{border-left:4px solid #4a6fa5;padding:0.2em 1em;background:#f6f8fc}"
)

#: TeX of the symbols the text names (rendered by :func:`report_html`; GitHub renders
#: ``$...$`` too): the master SPO's position error and estimate, the filtered reference's lag.
X1T = r"\tilde{x}_{1m}"
XH1 = r"\hat{x}_{1m}"
XH2 = r"\hat{x}_{2m}"
SAT_LAG = r"k_1 \operatorname{sat}(\tilde{x}_{1m})/c"

#: Column headers for people: the summary's keys as a reader says them, with units.
HEADERS: dict[str, str] = {
    "joint": "joint", "run": "run", "reference": "reference", "variant": "variant",
    "k_f": "force scale k_f", "diverged": "diverged", "episodes": "contact episodes",
    "touches": "touches", "contact_episodes": "contact episodes",
    "contact_touches": "touches", "contact_s": "contact [s]",
    "K_deg_s2": "robust gain K [deg/s²]", "alpha3_s": "α3 [1/s]",
    "beta_s_per_s": "β = B_s/J_s [1/s]", "estimate_lag_s": "estimate lag τ_lag [s]",
    "channel_share_pct": "channel share [%]",
    "direct_reference_gap_deg_s2": "term the direct reference drops [deg/s²]",
    "draws_above_paper": "draws above the paper", "exact_model_deg": "exact model [deg]",
    "exact_model_rms_tau_e_error_contact_pct": "exact model: RMS estimate error in contact [%]",
    "exact_pid_max_error_deg": "exact model: PID max error [deg]",
    "exact_smcspo_max_error_deg": "exact model: SMCSPO max error [deg]",
    "free_tau_e_hat_max_Nm": "reflected in free motion, max [N m]",
    "free_tau_e_hat_rms_Nm": "reflected in free motion, RMS [N m]",
    "imperfection_part_pct": "imperfections' part [%]", "lag_part_pct": "lag part [%]",
    "master_observer_deg": "master SPO error [deg]",
    "master_observer_share_pct": "master SPO share [%]",
    "max_abs_estimate_error_Nm": "max estimate error [N m]",
    "max_error_deg": "max error [deg]", "max_slave_tracking_deg": "max slave tracking [deg]",
    "max_tau_h_Nm": "max operator torque [N m]", "median_deg": "median [deg]",
    "median_met": "median", "paper_master_max_Nm": "paper: master max [N m]",
    "paper_master_t_s": "paper: master at [s]", "paper_max_error_deg": "paper: max error [deg]",
    "paper_max_trajectory_deg": "paper: max trajectory [deg]",
    "paper_slave_max_Nm": "paper: slave max [N m]", "paper_slave_t_s": "paper: slave at [s]",
    "paper_t_max_error_s": "paper: time of max error [s]",
    "pct_times_contact_s": "RMS error × contact [% s]",
    "peak_tau_e_Nm": "peak contact torque [N m]", "pid_max_error_deg": "PID max error [deg]",
    "pid_max_slave_tracking_deg": "PID max slave tracking [deg]",
    "pid_rms_error_deg": "PID RMS error [deg]",
    "predicted_reference_lag_deg": "predicted reference lag [deg]",
    "reference_lag_deg": "reference lag [deg]",
    "reference_lag_share_pct": "reference lag share [%]",
    "rms_tau_e_error_contact_Nm": "RMS estimate error in contact [N m]",
    "rms_tau_e_error_contact_pct": "RMS estimate error in contact [%]",
    "sim_master_max_Nm": "simulated: master max [N m]", "sim_master_t_s": "simulated: master at [s]",
    "sim_max_error_deg": "simulated: max error [deg]",
    "sim_max_trajectory_deg": "simulated: max trajectory [deg]",
    "sim_slave_max_Nm": "simulated: slave max [N m]", "sim_slave_t_s": "simulated: slave at [s]",
    "sim_t_max_error_s": "simulated: time of max error [s]",
    "sim_true_tau_e_max_Nm": "true reaction max [N m]",
    "sim_true_tau_e_t_s": "true reaction at [s]", "single_met": "single run",
    "single_run_deg": "single run [deg]", "slave_tracking_deg": "slave tracking [deg]",
    "slave_tracking_share_pct": "slave tracking share [%]",
    "smcspo_max_error_deg": "SMCSPO max error [deg]",
    "smcspo_max_slave_tracking_deg": "SMCSPO max slave tracking [deg]",
    "smcspo_rms_error_deg": "SMCSPO RMS error [deg]", "t_max_error_s": "time of max error [s]",
    "target_met": "target", "transparency_rms_error_pct": "transparency RMS error [%]",
    "worst_deg": "worst [deg]", "worst_met": "worst case", "worst_run_id": "worst run",
}

#: Units of the key endings :func:`header` reads when a key has no entry in HEADERS.
_UNITS = (("_deg_s2", "deg/s²"), ("_pct_per_s", "%/s"), ("_per_s", "1/s"), ("_deg", "deg"),
          ("_Nm", "N m"), ("_pct", "%"), ("_hz", "Hz"), ("_s", "s"))


def header(key: str) -> str:
    """A column's header for people: :data:`HEADERS`, else the key's words with its
    unit in brackets (``slave_inertia_ratio`` -> ``slave inertia ratio``,
    ``max_trajectory_deg`` -> ``max trajectory [deg]``)."""
    if key in HEADERS:
        return HEADERS[key]
    for end, unit in _UNITS:
        if key.endswith(end) and len(key) > len(end):
            return f"{key[:-len(end)].replace('_', ' ')} [{unit}]"
    return key.replace("_", " ")


def _cell(key: str, v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return ("met" if v else "**missed**") if key.endswith("_met") else ("yes" if v else "no")
    if isinstance(v, float):
        return f"{v:.4g}"
    if key == "joint" and v in LABELS:
        return LABELS[v]
    return str(v)


def _table(rows: list[dict], cols: list[str] | None = None) -> str:
    """A Markdown table of ``rows`` (dicts) in the columns ``cols`` (default: the first
    row's keys), headed for people (:func:`header`); ``summary.json`` and the CSV files
    keep the keys."""
    cols = cols or list(rows[0])
    lines = ["| " + " | ".join(header(c) for c in cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_cell(c, r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def _poles(ps) -> str:
    return ", ".join(f"{re_:.3g}" if abs(im) < 1e-9 else f"{re_:.3g} {'+' if im > 0 else '-'} {abs(im):.3g}j"
                     for re_, im in ps)


def _by_joint(items, fmt: Callable[[Any], str]) -> str:
    """``"end effector a, 2nd link b, base c"`` from ``(joint, item)`` pairs."""
    return ", ".join(f"{LABELS[j]} {fmt(x)}" for j, x in items)


def _range(vals, fmt: str = ".3g", unit: str = "") -> str:
    vals = [v for v in vals if v is not None]
    if not vals:
        return "-"
    lo, hi = min(vals), max(vals)
    return f"{lo:{fmt}}{unit}" if f"{lo:{fmt}}" == f"{hi:{fmt}}" else f"{lo:{fmt}}-{hi:{fmt}}{unit}"


def _budget_text(num: dict[str, Any]) -> list[str]:
    bud = [b for b in num["error_budget"] if not b.get("diverged")]
    sm = [b for b in bud if b["run"] == "smcspo"]
    ex = [b for b in bud if b["run"] == "smcspo, exact model"]
    if not sm:
        return ["The error budget runs diverged; no budget."]
    shares = [b["channel_share_pct"] for b in sm]
    channel = [b for b in sm if b["channel_share_pct"] is not None and b["channel_share_pct"] > 50.0]
    L = ["Each error is split into three parts that add up to it: the master SPO's position "
         rf"error ${X1T} = {XH1} - \theta_m$, the reference state's lag $x_d - {XH1}$ "
         rf"(${SAT_LAG}$ in steady motion, i.e. $k_1/(c \varepsilon_0)$ times ${X1T}$ inside "
         r"the observer's layer) and the slave's tracking error $\theta_s - x_d$; the first two "
         "are the channel master -> slave, on which the slave controller acts only through "
         "the reflected force, so it is nearly the same for both controllers. Values at the "
         "instant of the largest error, and the largest slave tracking error over the run."]
    if len(channel) == len(sm):
        L.append(
            f"At the largest error the channel makes {_range(shares, '.0f')} % of the SMCSPO "
            "error on every joint"
            + (" (above 100 %: the slave runs slightly ahead of x_d there)" if max(shares) > 100.5 else "")
            + ", and the slave's own tracking error stays below "
            f"{max(b['max_slave_tracking_deg'] for b in sm):.2g} deg over the whole run: the "
            "master-slave error is set by the master SPO's x1tilde_m and the reference lag "
            f"it causes (measured {_range([b['reference_lag_per_x1tilde'] for b in sm], '.2f')} "
            f"times x1tilde_m, predicted {sm[0]['reference_lag_per_x1tilde_predicted']:.3g}), "
            "not by the slave controller (the only part the robust gain K acts on).")
    else:
        slave_side = [LABELS[b["joint"]] for b in sm if b not in channel]
        L.append(f"The slave's tracking error is the larger part on {', '.join(slave_side)}; "
                 f"the channel makes {_range(shares, '.0f')} % of the error at the maximum.")
    corr = [(b["joint"], b["corr_x1tilde_m_dtau_h"]) for b in ex
            if b.get("corr_x1tilde_m_dtau_h") is not None]
    if corr:
        L.append("The master SPO's x1tilde_m follows the rate of change of the operator torque, "
                 "which that observer must estimate as the master's perturbation "
                 "(tau_h = J_m psi_m): on the exact model their correlation is "
                 f"{_by_joint(corr, lambda c: f'{c:.3f}')}.")
    return [" ".join(L), ""]


def _contact_text(num: dict[str, Any]) -> list[str]:
    pert = num["perturbation"]
    L = []
    for p in pert:
        j = LABELS[p["joint"]]
        if p["slave_peak_in_contact"]:
            s = (f"{j}: the slave's largest estimated perturbation ({p['sim_slave_max_Nm']:.4g} N m at "
                 f"{p['sim_slave_t_s']:.3g} s) is the contact; in free motion it reaches "
                 f"{p['sim_slave_max_free_motion_Nm']:.4g} N m (the slave's model error).")
        else:
            s = (f"{j}: the slave's largest estimated perturbation ({p['sim_slave_max_Nm']:.4g} N m at "
                 f"{p['sim_slave_t_s']:.3g} s) is in free motion, i.e. the slave's model error, "
                 f"not the contact (true peak {p['sim_true_tau_e_max_Nm']:.4g} N m).")
        s += (f" The true contact torque peaks at {p['sim_true_tau_e_t_s']:.3g} s (the paper's "
              f"perturbation peaks: {p['paper_slave_t_s']:g} s).")
        if p["master_slave_corr_contact"] is not None:
            s += (" During contact the master's and slave's J psihat correlate at "
                  f"{p['master_slave_corr_contact']:.2f}"
                  + (" (opposite signs, as in the paper)." if p["master_slave_corr_contact"] < 0
                     else " (the paper reports opposite signs)."))
        L += [s, ""]
    # what the operator feels
    L += ["### What the operator feels", "",
          "Eq. 41 acts on the master SPO's estimates, so the torque the hand holds is not "
          r"exactly the scaled reaction $k_f \tau_e$. The transparency error "
          r"(`transparency_rms_error_pct`) is the RMS over contact of $\tau_h - k_f \tau_e$ "
          r"in percent of $k_f$ times the peak contact torque; *reflected in free motion* "
          r"(`free_tau_e_hat_*`) is the reaction $\hat\tau_e$ the master reflects while "
          r"nothing touches the slave (the operator feels $k_f$ times it).", "",
          _table(pert, ["joint", "k_f", "transparency_rms_error_pct", "free_tau_e_hat_max_Nm",
                        "free_tau_e_hat_rms_Nm", "sim_true_tau_e_max_Nm"]), ""]
    # episodes
    L += ["### Contact episodes", "",
          f"A contact episode is a run of touches (periods of non-zero true contact torque) "
          f"each starting less than {CONTACT_GAP_S * 1e3:g} ms after the previous one ended; a "
          f"re-touch (any touch of an episode but its longest) counts as brief when it lasts at "
          f"most {RETOUCH_MAX_S * 1e3:g} ms and stays below {100 * RETOUCH_MAX_FRACTION:g} % "
          "of the episode's peak torque.", ""]
    for p in pert:
        j = LABELS[p["joint"]]
        s = f"- {j}: {p['contact_episodes']} episode(s), {p['contact_touches']} touch(es)"
        for e in p["episodes"]:
            s += f"; {e['start_s']:.3f}-{e['end_s']:.3f} s, peak {e['peak_Nm']:.4g} N m"
            if e["retouch_s"]:
                s += (f", re-touches of {_range([d * 1e3 for d in e['retouch_s']], '.0f')} ms "
                      f"and at most {max(e['retouch_peak_Nm']):.3g} N m "
                      f"({'brief' if e['retouches_brief'] else '**not brief**'})")
                pen = e["gap_min_penetration_deg"]
                if pen is not None and pen > 0:
                    s += (f"; the slave stays at least {pen:.2g} deg inside the object between the "
                          "touches, so only the spring-damper force max(0, k d + b d') dropped to "
                          "zero as the slave withdrew, not the contact itself")
                elif pen is not None:
                    s += "; the slave leaves the object between the touches"
        L.append(s + ".")
    L.append("")
    # estimate error
    L += ["### What the reaction-torque estimate error is made of", "",
          r"The SPO is linear inside its layers, $\hat\psi = H(p)\,\psi$ with", "",
          r"$$H(p) = \frac{\alpha_3^2 b}{p (p + \beta)(p + a) + b p + \alpha_3^2 b},\quad "
          r"a = \frac{k_1}{\varepsilon_0},\quad b = \frac{k_2}{\varepsilon_0},\quad "
          r"\beta = \frac{B_s}{J_s};$$", "",
          r"for a slowly changing torque $H$ is a delay "
          r"$\tau_{lag} = (a \beta + b)/(\alpha_3^2 b)$. "
          r"Passing the true $\tau_e$ through $H$ gives the estimate an exact model would make "
          r"(*lag part*); $\hat\tau_e - H \tau_e$ is what the imperfections add. RMS during "
          "contact, % of the peak contact torque:", "",
          _table(pert, ["joint", "rms_tau_e_error_contact_pct", "lag_part_pct", "imperfection_part_pct",
                        "exact_model_rms_tau_e_error_contact_pct", "estimate_lag_s", "alpha3_s",
                        "beta_s_per_s", "max_abs_estimate_error_Nm"]), ""]
    for p in pert:
        j = LABELS[p["joint"]]
        verdict = "met" if p["target_met"] else "**missed**"
        lag_dominates = (p["lag_part_pct"] is not None and p["imperfection_part_pct"] is not None
                         and p["lag_part_pct"] > p["imperfection_part_pct"])
        s = (f"{j}: {p['rms_tau_e_error_contact_pct']:.3g} % ({verdict}); the observer's lag "
             f"accounts for {p['lag_part_pct']:.3g} % and the imperfections for "
             f"{p['imperfection_part_pct']:.3g} %, so the error is "
             + ("mostly lag" if lag_dominates else "mostly the imperfections") + ".")
        if not p["target_met"] and lag_dominates:
            need = CONTACT_TARGET_PCT / p["estimate_lag_s"]
            s += (f" With alpha3 = {p['alpha3_s']:g} (Table 3) and beta = B_s/J_s = "
                  f"{p['beta_s_per_s']:.3g} 1/s, tau_lag = {p['estimate_lag_s']:.3g} s; an error of "
                  "tau_lag times the torque's rate stays within 5 % of the peak only if the "
                  f"contact torque changes by at most 5 %/tau_lag = {need:.3g} % of its peak per "
                  f"second (RMS); in this run it changes by {p['rms_rate_pct_per_s']:.3g} %/s.")
        L.append(s)
    L.append("")
    # variants
    for joint in CONTACT:
        vs = [v for v in num["contact_variants"] if v["joint"] == joint]
        if len(vs) <= 2:
            continue
        L += [f"### {LABELS[joint].capitalize()}: contact variants (imperfections unchanged)", "",
              _table(vs, ["variant", "rms_tau_e_error_contact_pct", "contact_s", "pct_times_contact_s",
                          "peak_tau_e_Nm", "episodes", "touches", "max_error_deg", "target_met"]), ""]
        ok = [v for v in vs if v["target_met"] and v["episodes"] == 1 and v["kind"] != "exact"]
        s = []
        proto = next(v for v in vs if v["kind"] == "protocol")
        if ok:
            s.append("Reaches 5 % with one contact episode: "
                     + "; ".join(f"'{v['variant']}' ({v['rms_tau_e_error_contact_pct']:.3g} %, "
                                 f"{v['contact_s']:.3g} s of contact, master-slave error "
                                 f"{v['max_error_deg']:.3g} deg against the protocol's "
                                 f"{proto['max_error_deg']:.3g} deg)" for v in ok)
                     + ". Reported, not adopted: the target is judged on the paper-protocol "
                     "press, and a motion chosen after the fact to pass it would be a tuning.")
        else:
            s.append("No variant reaches 5 % with one contact episode.")
        for v in vs:
            if v["kind"] == "obstacle":
                d = v["rms_tau_e_error_contact_pct"] - proto["rms_tau_e_error_contact_pct"]
                s.append(f"{v['variant'][0].upper()}{v['variant'][1:]}: "
                         f"{v['rms_tau_e_error_contact_pct']:.3g} % ({d:+.2g} points).")
        press = [v for v in vs if v["kind"] in ("protocol", "press") and v["episodes"] == 1]
        prods = [v["pct_times_contact_s"] for v in press if v["pct_times_contact_s"] is not None]
        if len(prods) >= 2:
            need_s = float(np.mean(prods)) / CONTACT_TARGET_PCT
            s.append("Over the press timings with one contact episode, RMS % times contact "
                     f"duration stays at {_range(prods, '.3g')} % s: a fixed lag error spread "
                     f"over a longer contact. 5 % would need about {need_s:.3g} s of contact, "
                     f"against {proto['contact_s']:.3g} s in the paper protocol.")
        for v in vs:
            if v["kind"] == "press" and v["episodes"] > 1:
                early = v["first_contact_s"] is not None and v["first_contact_s"] < v["approach_end_s"]
                s.append(f"'{v['variant']}' makes {v['episodes']} contact episodes"
                         + (f", the first at {v['first_contact_s']:.3g} s, before the approach ends "
                            f"({v['approach_end_s']:g} s): the fast approach carries the slave into "
                            "the object" if early else "")
                         + f" (master-slave error {v['max_error_deg']:.3g} deg), so the press "
                         "cannot start much earlier before the paper's 14 s peak with the operator "
                         "starting from rest at 2 s.")
        L += [" ".join(s), ""]
    return L


def _margin(r: dict[str, Any]) -> str:
    """PID's maximum error minus SMCSPO's, in deg and % of PID's."""
    d = r["pid_max_error_deg"] - r["smcspo_max_error_deg"]
    return f"{d:+.2g} deg ({100 * d / r['pid_max_error_deg']:+.0f} %)"


def _pid_text(num: dict[str, Any]) -> list[str]:
    pid = num["pid_comparison"]["rows"]
    bud = {(b["joint"], b["run"]): b for b in num["error_budget"] if not b.get("diverged")}
    better = [r for r in pid if r["smcspo_better"]]
    worse = [r for r in pid if not r["smcspo_better"]]
    L = [f"SMCSPO's maximum error is below PID's on {len(better)} of {len(pid)} joints"
         + (f" (not on {', '.join(LABELS[r['joint']] for r in worse)})" if worse else "")
         + ", by " + _by_joint([(r["joint"], r) for r in pid], _margin)
         + ". Both follow the same master and channel, so the channel part of their error is "
         "nearly the same (error budget above); they differ in the slave's tracking part "
         "theta_s - x_d."]
    for r in pid:
        j = r["joint"]
        bs, bp = bud.get((j, "smcspo")), bud.get((j, "pid"))
        if bs is None or bp is None:
            continue
        s = (f"{LABELS[j]}: at the largest error SMCSPO's tracking part is "
             f"{bs['slave_tracking_deg']:+.3g} deg, PID's {bp['slave_tracking_deg']:+.3g} deg; "
             f"over the run max |theta_s - x_d| is {bs['max_slave_tracking_deg']:.3g} vs "
             f"{bp['max_slave_tracking_deg']:.3g} deg.")
        if r["smcspo_better"] and bs["max_slave_tracking_deg"] >= bp["max_slave_tracking_deg"]:
            channel = bs["master_observer_deg"] + bs["reference_lag_deg"]
            s += (" SMCSPO wins here although its slave is not closer to x_d over the run"
                  + (": at the largest error its tracking part has the opposite sign of the "
                     "channel part and takes a little off it." if channel * bs["slave_tracking_deg"] < 0
                     else "."))
        L.append(s)
    larger = [r for r in pid if r["exact_smcspo_max_error_deg"] > r["smcspo_max_error_deg"]
              and r["exact_pid_max_error_deg"] > r["pid_max_error_deg"]]
    if larger:
        L.append("On the exact model both controllers' errors are larger than with the "
                 "imperfections on, on " + ", ".join(LABELS[r["joint"]] for r in larger) + " ("
                 + _by_joint([(r["joint"], r) for r in larger],
                             lambda r: f"SMCSPO {r['exact_smcspo_max_error_deg']:.3g} vs "
                                       f"{r['smcspo_max_error_deg']:.3g}, PID "
                                       f"{r['exact_pid_max_error_deg']:.3g} vs {r['pid_max_error_deg']:.3g} deg")
                 + "); the next section finds why.")
    return [" ".join(L), ""]


def _mismatch_text(num: dict[str, Any]) -> list[str]:
    st = num["exact_vs_mismatch"]
    L = []
    confirmed = []
    for joint in FREE_MOTION:
        rows = [r for r in st if r["joint"] == joint]
        ex = next(r for r in rows if r["run"] == "exact model")
        imp = next(r for r in rows if r["run"] == "imperfections on")
        nokf = next(r for r in rows if r["run"] == "imperfections on, k_f = 0")
        fac = [r for r in rows if "factor" in r]
        top = max(fac, key=lambda r: abs(r["max_error_deg"] - ex["max_error_deg"]))
        master = max(abs(r["max_error_deg"] - ex["max_error_deg"]) for r in fac
                     if r["factor"].startswith("master"))
        bd = next((r for r in rows if "B_d" in r), None)
        master_txt = "less than 0.001 deg" if master < 5e-4 else f"at most {master:.2g} deg"
        s = (f"{LABELS[joint]}: exact model {ex['max_error_deg']:.3g} deg, imperfections on "
             f"{imp['max_error_deg']:.3g} deg. One factor at a time on the exact model, "
             f"{top['factor']} moves it most ({top['max_error_deg']:.3g} deg); the master's "
             f"inertia and damping change it by {master_txt}. With force reflection "
             f"off (k_f = 0) the mismatched run gives {nokf['max_error_deg']:.3g} deg")
        if bd is not None:
            s += (f"; the exact model with B_d lowered by k_f (1 - r) B_s to {bd['B_d']:.3g} N m s/rad "
                  f"gives {bd['max_error_deg']:.3g} deg")
        s += (f". Peak operator torque: exact {ex['max_tau_h_Nm']:.3g}, imperfections on "
              f"{imp['max_tau_h_Nm']:.3g}, k_f = 0 {nokf['max_tau_h_Nm']:.3g} N m.")
        L.append("- " + s)
        if (top["factor"] == "slave_damping"
                and abs(nokf["max_error_deg"] - ex["max_error_deg"]) <= 0.25 * ex["max_error_deg"]
                and (bd is None or bd["max_error_deg"] < ex["max_error_deg"])):
            confirmed.append(joint)
    L.append("")
    mech = ("the slave plant's damping is lower than its model by (1 - r) B_s, so the slave SPO "
            "reads (1 - r) B_s omega_s as an external torque pushing the slave along; the master "
            "reflects k_f tau_e_hat, a negative damping k_f (1 - r) B_s that cancels part of the "
            "impedance's B_d; the operator then pushes against less, the master's perturbation "
            "tau_h/J_m changes more slowly, the master SPO's x1tilde_m is smaller, and with it the "
            "channel part of the error (error budget), for both controllers alike")
    if len(confirmed) == len(FREE_MOTION):
        L += [f"Why the exact model gives the larger error, on every joint: {mech}. The "
              "master's own mismatch (which would slow the master) plays no part.", ""]
    elif confirmed:
        L += [f"On {', '.join(LABELS[j] for j in confirmed)} the larger exact-model error has this "
              f"reason: {mech}. On the other joints these runs do not confirm it.", ""]
    else:
        L += ["These runs do not single out slave damping reflected through k_f as the reason "
              "for the exact model's larger error.", ""]
    return L


def _sweep_text(num: dict[str, Any]) -> list[str]:
    sw = [r for r in num["mismatch_sweep_end_effector"] if not (r["smcspo_diverged"] or r["pid_diverged"])]
    if not sw:
        return []
    below = sum(r["smcspo_max_error_deg"] < r["pid_max_error_deg"] for r in sw)
    ratios = [r["slave_inertia_ratio"] for r in sw]
    return [f"Over slave inertia x{min(ratios):g}-x{max(ratios):g} the SMCSPO maximum error spans "
            f"{_range([r['smcspo_max_error_deg'] for r in sw])} deg and PID's "
            f"{_range([r['pid_max_error_deg'] for r in sw])} deg; SMCSPO is below PID at {below} of "
            f"{len(sw)} ratios.", ""]


def _met(ok: bool) -> str:
    return "met" if ok else "**missed**"


def _robust_text(num: dict[str, Any]) -> list[str]:
    """Table 4 over the mismatch draws (``num["robust_table4"]``)."""
    rb = num.get("robust_table4")
    if not rb:
        return ["No Table 4 over mismatch draws on this slave model: the draws are of the "
                "identified model's true/model ratios (the physical slave's parameters are "
                "the plant).", ""]
    dist = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in rb["distribution"].items())
    paper_ref = rb["default_reference"]["paper_scenarios"]
    L = [f"The single run above has one chosen mismatch. Here the built-in sweep "
         f"`{rb['sweep']}` draws {rb['draws']} mismatches of both signs (true/model, one value "
         f"for every joint, each ratio independently: {dist}); every free-motion experiment "
         "is run with the same draws, with each desired trajectory (`controller.reference`, "
         f"next section; the paper scenarios use `{paper_ref}`). These {rb['runs']} runs "
         f"took {rb['wall_time_s']:.1f} s of this report's time. Maximum error per joint "
         "[deg]; *worst run* is the draw's run_id (`smcspo sweep` numbers them alike).", "",
         _table(rb["rows"], ["joint", "reference", "paper_max_error_deg", "single_run_deg",
                             "exact_model_deg", "median_deg", "worst_deg", "worst_run_id",
                             "draws_above_paper", "diverged", "single_met", "median_met",
                             "worst_met"]), ""]
    for ref in dict.fromkeys(r["reference"] for r in rb["rows"]):
        rows = [r for r in rb["rows"] if r["reference"] == ref]
        L.append(f"- Reference `{ref}` against the paper: single run "
                 + ", ".join(f"{LABELS[r['joint']]} {_met(r['single_met'])}" for r in rows)
                 + "; median " + ", ".join(f"{LABELS[r['joint']]} {_met(r['median_met'])}"
                                           for r in rows)
                 + "; worst case " + ", ".join(f"{LABELS[r['joint']]} {_met(r['worst_met'])}"
                                               for r in rows) + ".")
    L.append("")
    over = rb["above_paper"]
    if over:
        L.append("Draws above the paper's value (run_id: slave inertia / slave damping / master "
                 "inertia / master damping ratios, maximum error; all in `summary.json`, "
                 "`robust_table4.above_paper`):")
        L.append("")
        for ref in dict.fromkeys(r["reference"] for r in rb["rows"]):
            for joint in FREE_MOTION:
                xs = [x for x in over if x["reference"] == ref and x["joint"] == joint]
                if not xs:
                    continue
                row = next(r for r in rb["rows"] if r["reference"] == ref and r["joint"] == joint)
                items = "; ".join(
                    f"#{x['run_id']}: {x['slave_inertia']:.2f}/{x['slave_damping']:.2f}/"
                    f"{x['master_inertia']:.2f}/{x['master_damping']:.2f}, "
                    + ("diverged" if x["diverged"] else f"{x['max_error_deg']:.3g} deg") for x in xs)
                lo = min(x["slave_damping"] for x in xs)
                L.append(f"- `{ref}`, {LABELS[joint]} ({len(xs)} of {row['draws']}; slave damping "
                         f"x{lo:.2f} or more): {items}.")
        L.append("")
    else:
        L += ["No draw exceeds the paper's value with either reference.", ""]
    return L


def _reference_text(num: dict[str, Any]) -> list[str]:
    """The new section: the desired trajectory, the lag's share, contact, the default."""
    rb = num.get("robust_table4")
    L = ["## The desired trajectory: filtered or direct (`controller.reference`)", "",
         r"Both build $x_d$ from the master SPO's message with exact rates where they can "
         "(`control/reference.py` derives them from eq. 42-46 and eq. 9-10). *filtered*: "
         rf"$x_d$ is a state following ${XH1}$ at the bandwidth $c$, "
         rf"$\dot x_d = {XH2} + c\,({XH1} - x_d)$; its rates are exact, and it lags "
         rf"${XH1}$ by ${SAT_LAG}$, $k_1/(c \varepsilon_0)$ times the master observer's "
         rf"error ${X1T} = {XH1} - \theta_m$ inside its layer. *direct*: $x_d = {XH1}$, "
         rf"$\dot x_d = \dot{{\hat{{x}}}}_{{1m}} = {XH2} - k_1 \operatorname{{sat}}({X1T})$ "
         rf"(exact) and $\ddot x_d = \dot{{\hat{{x}}}}_{{2m}}$, which drops "
         rf"$-k_1 \frac{{d}}{{dt}} \operatorname{{sat}}({X1T})$ from the exact "
         "second derivative (it needs the master's true rate, which neither station "
         "measures). The dropped term is zero outside the observer's layer and the rate of "
         "its error inside; the sliding law rejects it with K, so the direct reference's "
         r"error is the filtered one's lag high-passed by $p/(p + K/e)$.", "",
         "### The reference lag's share of the maximum error", "",
         "At the instant of the largest error, each part and its share of it (signed, the "
         "shares add up to 100 %): the reference lag x_d - xhat1_m, what the filtered "
         "reference's steady lag k1 sat(x1tilde_m)/c predicts there, the master observer's "
         "error x1tilde_m and the rest (the slave's tracking theta_s - x_d). "
         "direct_reference_gap_deg_s2 is the largest |k1 d/dt sat(x1tilde_m)| over the run "
         "(on the true master angle), the term the direct reference drops, against the "
         "robust gain K.", "",
         _table(num["reference_budget"], ["joint", "reference", "run", "max_error_deg",
                                          "reference_lag_deg", "reference_lag_share_pct",
                                          "predicted_reference_lag_deg", "master_observer_deg",
                                          "master_observer_share_pct", "slave_tracking_deg",
                                          "slave_tracking_share_pct",
                                          "direct_reference_gap_deg_s2", "K_deg_s2"]), ""]
    filt = [b for b in num["reference_budget"] if b["reference"] == "filtered"
            and not b.get("diverged")]
    if filt:
        L += ["With the filtered reference the lag makes "
              f"{_range([b['reference_lag_share_pct'] for b in filt], '.0f')} % of the maximum "
              f"error and the master observer's error {_range([b['master_observer_share_pct'] for b in filt], '.0f')} %; "
              "the lag is within "
              f"{max(abs(b['reference_lag_deg'] - b['predicted_reference_lag_deg']) for b in filt):.2g} "
              "deg of its prediction k1 sat(x1tilde_m)/c. With the direct reference the lag is "
              "zero and the error is nearly the master observer's alone."]
        direct = [b for b in num["reference_budget"] if b["reference"] == "direct"
                  and not b.get("diverged")]
        above = [b for b in direct if b["direct_reference_gap_deg_s2"] > b["K_deg_s2"]]
        exact_ok = all(b["direct_reference_gap_deg_s2"] < b["K_deg_s2"] for b in direct
                       if b["run"] == "exact model")
        L[-1] += (" The term it drops stays below K on the exact model on every joint"
                  if exact_ok else " The term it drops exceeds K on the exact model on "
                  + ", ".join(LABELS[b["joint"]] for b in direct
                              if b["run"] == "exact model" and b in above))
        if any(b["run"] == "imperfections on" for b in above):
            L[-1] += ("; with the imperfections on (sensor noise and quantisation in "
                      "xhat1_m - theta_m) it exceeds K on "
                      + ", ".join(f"{LABELS[b['joint']]} ({b['direct_reference_gap_deg_s2']:.3g} "
                                  f"against {b['K_deg_s2']:g})" for b in above
                                  if b["run"] == "imperfections on")
                      + ", and the slave's tracking part theta_s - x_d stays at most "
                      f"{max(b['max_slave_tracking_deg'] for b in direct):.2g} deg over the run")
        L += [L.pop() + ".", ""]
    L += ["### Contact experiments with each reference", "",
          "Not part of the choice below, which is made on Table 4; shown because the "
          "reference also shapes how the slave presses.", "",
          _table(num["reference_contact"], ["joint", "reference", "max_error_deg",
                                            "peak_tau_e_Nm", "rms_tau_e_error_contact_pct",
                                            "contact_s", "episodes", "touches"]), ""]
    for joint in CONTACT:
        by = {r["reference"]: r for r in num["reference_contact"] if r["joint"] == joint}
        if {"filtered", "direct"} <= set(by):
            f, d = by["filtered"], by["direct"]
            g = lambda v, spec: "-" if v is None else f"{v:{spec}}"  # noqa: E731
            L.append(f"- {LABELS[joint]}: with the direct reference the peak contact torque is "
                     f"{g(d['peak_tau_e_Nm'], '.4g')} N m against {g(f['peak_tau_e_Nm'], '.4g')}, "
                     f"the estimate error {g(d['rms_tau_e_error_contact_pct'], '.3g')} % against "
                     f"{g(f['rms_tau_e_error_contact_pct'], '.3g')} %, {d['episodes']} contact "
                     f"episode(s) against {f['episodes']}.")
    L.append("")
    if rb:
        d = rb["default_reference"]
        cmp_ = rb["comparison"]
        if rb["better_reference"]:
            s = (f"On the robust Table 4, `{rb['better_reference']}` has the lower median and "
                 "the lower worst case on every joint")
        else:
            s = ("On the robust Table 4 neither reference is lower on both the median and the "
                 "worst case on every joint: "
                 + "; ".join(f"{LABELS[j]}: median `{c['lowest_median']}`, worst `{c['lowest_worst']}`"
                             for j, c in cmp_.items()))
        L += [s + f". Default: `{d['user_scenarios']}` for user scenarios (the `paper` "
              f"preset); the paper scenarios set `{d['paper_scenarios']}`, the reference the "
              "single-run Table 4 above reproduces the paper with.", ""]
    return L


def _summary(num: dict[str, Any]) -> list[str]:
    """The findings up front: every target met or missed, and the main numbers."""
    tg = num["targets"]
    verdicts = [(t, j, ok) for t, rows in tg.items() for j, ok in rows.items()]
    missed = [(t, j) for t, j, ok in verdicts if not ok]
    names = {"max_error_at_most_paper": "maximum error at most the paper's",
             "smcspo_below_pid": "SMCSPO's error below PID's",
             "contact_estimate_rms_at_most_5pct": "contact estimate within 5 %"}
    L = ["## Summary", "",
         f"**{len(verdicts) - len(missed)} of {len(verdicts)} targets met**"
         + (": missed " + "; ".join(f"{names.get(t, t)} on the {LABELS[j]}" for t, j in missed)
            if missed else ", none missed") + ".", ""]
    L.append("- Table 4, maximum master-slave error [deg], simulated against the paper: "
             + _by_joint([(r["joint"], r) for r in num["table4"]],
                         lambda r: f"{r['sim_max_error_deg']:.3g} ({r['paper_max_error_deg']:g})")
             + ".")
    rb = num.get("robust_table4")
    if rb:
        ref = rb["default_reference"]["paper_scenarios"]
        rows = [r for r in rb["rows"] if r["reference"] == ref]
        L.append(f"- Over {rb['draws']} model mismatches of both signs (reference `{ref}`), "
                 "median / worst [deg]: "
                 + _by_joint([(r["joint"], r) for r in rows],
                             lambda r: f"{r['median_deg']:.3g} / {r['worst_deg']:.3g}") + ".")
    L.append("- SMCSPO against PID, maximum error [deg]: "
             + _by_joint([(r["joint"], r) for r in num["pid_comparison"]["rows"]],
                         lambda r: f"{r['smcspo_max_error_deg']:.3g} vs {r['pid_max_error_deg']:.3g}")
             + ".")
    L.append("- Reaction-torque estimate in contact, RMS error in % of the peak contact torque "
             "(target 5 %): "
             + _by_joint([(p["joint"], p) for p in num["perturbation"]],
                         lambda p: f"{p['rms_tau_e_error_contact_pct']:.3g} %") + ".")
    if num.get("diverged_runs"):
        L.append(f"- **Diverged runs**: {', '.join(num['diverged_runs'])}.")
    return L + [""]


def report_markdown(num: dict[str, Any], wall_s: float) -> str:
    """The report, as Markdown; figures referenced as ``figNN.png`` beside it."""
    t4 = num["table4"]
    pert = num["perturbation"]
    pid = num["pid_comparison"]["rows"]
    tg = num["targets"]
    L = []
    L += ["# SMCSPO bilateral teleoperation: reproduction of the paper's Section 6", "",
          "Electronics 2018, *Estimated Reaction Force-Based Bilateral Control between 3DOF "
          "Master and Hydraulic Slave Manipulators for Dismantlement*. Produced by "
          f"`smcspo reproduce --slave {num['slave_model']}` in {wall_s:.1f} s. Every number "
          "below is in `summary.json`.", ""]
    L += _summary(num)
    L += ["## Imperfections on in every run (unless marked *exact model*)", ""]
    L += [f"- {s}" for s in num["imperfections"]]
    if num.get("overrides"):
        ov = num["overrides"]
        where = f" from `{ov['file']}`" if ov.get("file") else ""
        L += [f"- **Not the paper's gains**: every run is made with these overrides{where} "
              "(e.g. gains tuned by `smcspo tune`), not Table 3's: "
              + ", ".join(f"`{k}` = {v}" for k, v in ov["values"].items()) + "."]
    if num.get("diverged_runs"):
        L += [f"- **Diverged runs**: {', '.join(num['diverged_runs'])}."]
    L += ["", "## Targets", ""]

    def verdict(d):
        return ", ".join(f"{LABELS[j]}: {'met' if ok else '**missed**'}" for j, ok in d.items())
    paper_max = ", ".join(f"{TABLE4[j].max_error_deg:g}" for j in TABLE4)
    L += [f"- Simulated maximum error at most the paper's ({paper_max} deg): {verdict(tg['max_error_at_most_paper'])}.",
          f"- SMCSPO's error below PID's on every joint: {verdict(tg['smcspo_below_pid'])}.",
          f"- Contact estimate RMS error at most 5 % of the peak contact torque: {verdict(tg['contact_estimate_rms_at_most_5pct'])}.",
          ""]
    L += ["## Table 4: maximum master-slave error and maximum trajectory", "",
          "Written to `table4.csv`.", "",
          _table(t4, ["joint", "paper_max_error_deg", "sim_max_error_deg",
                      "paper_max_trajectory_deg", "sim_max_trajectory_deg",
                      "paper_t_max_error_s", "sim_t_max_error_s", "target_met"]), ""]
    L += ["### Table 4 over model mismatch of both signs", ""]
    L += _robust_text(num)
    L += ["### What the master-slave error is made of", "",
          _table(num["error_budget"], ["joint", "run", "max_error_deg", "t_max_error_s",
                                       "master_observer_deg", "reference_lag_deg",
                                       "slave_tracking_deg", "channel_share_pct",
                                       "max_slave_tracking_deg"]), ""]
    L += _budget_text(num)
    L += _reference_text(num)
    L += ["## Experiments", ""]
    for stem, cap in FIGURES.items():
        L += [f"### {stem}: {cap}", "", f"![{stem}]({stem}.png)", ""]
        if stem in ("fig12", "fig17", "fig22"):
            r = next(x for x in t4 if x["joint"] == {"fig12": "end_effector", "fig17": "link2",
                                                       "fig22": "base"}[stem])
            L += [f"Paper: max {r['paper_max_error_deg']:g} deg at {r['paper_t_max_error_s']:g} s. "
                  f"Simulation: {r['sim_max_error_deg']:.3g} deg at {r['sim_t_max_error_s']:.3g} s.", ""]
    L += ["## Perturbation (experiments 2 and 4)", "",
          "Paper maxima and times beside the simulation's; the simulation also knows the true "
          "reaction torque (the paper had no force sensor). Written to `perturbation.csv`.", "",
          _table(pert, ["joint", "paper_master_max_Nm", "paper_master_t_s", "sim_master_max_Nm",
                        "sim_master_t_s", "paper_slave_max_Nm", "paper_slave_t_s",
                        "sim_slave_max_Nm", "sim_slave_t_s", "sim_true_tau_e_max_Nm",
                        "sim_true_tau_e_t_s", "rms_tau_e_error_contact_Nm",
                        "rms_tau_e_error_contact_pct", "exact_model_rms_tau_e_error_contact_pct",
                        "contact_episodes", "contact_touches"]), ""]
    L += _contact_text(num)
    L += ["## PID against SMCSPO (Fig. 10)", "",
          f"PID on the slave, tuned to the same dominant closed-loop bandwidth as the SMCSPO "
          f"design ($c = \\lambda_d = l$ = {PID_BANDWIDTH:g} 1/s): its gains put the dominant "
          f"poles of the model plant $J_s s^2 + B_s s$ at -{PID_BANDWIDTH:g} 1/s with $k_d \\ge 0$, "
          r"a triple pole where $3 l J_s \ge B_s$ (the derivative filter's pole beside it), else "
          r"$k_d = 0$, a double pole at $-l$ and the third at $-(B_s/J_s - 2 l)$, where the plant's "
          "own damping puts it (a triple pole there would need kd < 0, taking away damping "
          "the plant may not have). Closed-loop poles [1/s]: "
          + _by_joint(num["pid_comparison"]["poles_per_s"].items(),
                      lambda ps: ", ".join(f"{p:.3g}" for p in ps))
          + ". Derivative filtered (5 ms), integrator clamped and frozen in saturation. "
          "Same operator motion, same plant, same imperfections, same master, "
          "force reflection and x_d. Written to `pid_comparison.csv`.", "",
          _table(pid, ["joint", "smcspo_max_error_deg", "pid_max_error_deg", "smcspo_rms_error_deg",
                       "pid_rms_error_deg", "smcspo_max_slave_tracking_deg",
                       "pid_max_slave_tracking_deg", "exact_smcspo_max_error_deg",
                       "exact_pid_max_error_deg"]), ""]
    L += _pid_text(num)
    L += ["### Exact model against mismatch", "",
          "SMCSPO, free-motion experiments: the exact model, each mismatch factor put back "
          "alone, the imperfect run, the imperfect run without force reflection, and the exact "
          "model with the master's damping lowered as the reflected slave damping deficit "
          "lowers it.", "",
          _table(num["exact_vs_mismatch"], ["joint", "run", "max_error_deg", "max_tau_h_Nm"]), ""]
    L += _mismatch_text(num)
    if num["mismatch_sweep_end_effector"]:
        L += ["Mismatch sweep, end effector (slave inertia ratio true/model, other imperfections as above):", "",
              _table(num["mismatch_sweep_end_effector"]), ""]
    else:
        L += ["No slave-inertia sweep on this slave model: its true/model ratio belongs to the "
              "identified model (the physical slave's parameters are the plant).", ""]
    L += _sweep_text(num)
    L += ["## Combined run (Fig. 23)", "",
          _table([{"joint": j, **v} for j, v in num["combined_max_trajectory"].items()]), ""]
    L += ["## Table 3 (gain check)", ""]
    t3 = num["table3"]
    k1_sq = TABLE3.k1**2 / TABLE3.eps0_deg
    for j in PAPER_ROW_ORDER:
        s = t3["slave"][j]
        L += [f"- {LABELS[j]} (alpha3 = {s['alpha3']:g}, K = {s['K']:g}): observer alone (eq. 31) "
              f"{'stable' if s['stable'] else '**unstable**'}, poles {_poles(s['observer_poles'])}; "
              f"closed loop with the plant's damping {'stable' if s['closed_loop_stable'] else 'unstable'}, "
              f"poles {_poles(s['closed_loop_poles'])}; eq. 28 ($K \\ge k_1^2/\\varepsilon_0$ = {k1_sq:g}) "
              f"{'satisfied' if s['eq28_satisfied'] else 'fails'}."]
    pp = t3["pole_placement_alpha3"]
    L += [f"- Pole-placement alpha3 = sqrt({TABLE3.lambda_d:g}/3) leaves a slow closed-loop pole at "
          f"{pp['end_effector']['closed_loop_poles'][0][0]:.3g} (end effector) and "
          f"{pp['link2']['closed_loop_poles'][0][0]:.3g} (2nd link) 1/s, which may be why the "
          "authors raised alpha3.",
          "- On the master's light plant alpha3 = 10 is "
          f"{'unstable' if not t3['master']['link2']['observer_stable_with_plant'] else 'stable'} "
          f"with the master's damping; the master SPO uses lambda_d = {TABLE3.lambda_d:g}.", ""]
    L += ["## Departures from the printed paper", ""]
    L += [f"- {departure_text(d)}" for d in num["departures"]]
    L += ["", "## Files", "",
          "`fig10.png` .. `fig23.png`, `table4.csv`, `perturbation.csv`, `pid_comparison.csv`, "
          "`summary.json`, `report.md`, `report.html`.", ""]
    return "\n".join(L)

def departure_text(d: dict[str, str]) -> str:
    """One entry of ``summary.json``'s ``departures`` as the report's sentence: the paper's
    (:func:`smcspo.paper.departure_sentence`) and what this run shows of it."""
    text = departure_sentence(Departure(*(d[k] for k in Departure._fields)))
    return f"{text} {d['in_this_run']}" if d["in_this_run"] else text


#: Code in Markdown (a fenced block or a span), where ``$`` is not mathematics.
_CODE = re.compile(r"(```.*?```|`[^`\n]*`)", re.S)
#: ``$$...$$`` (a displayed equation) and ``$...$`` (inline; not beside a space inside,
#: so that "$5 and $6" stays text).
_MATH = re.compile(r"\$\$(.+?)\$\$|\$(?=\S)([^$\n]+?)(?<=\S)\$", re.S)


def _math_to_mathml(md: str) -> tuple[str, dict[str, str]]:
    """Replace each ``$...$`` / ``$$...$$`` outside code by a placeholder word, and give
    the MathML of each (``latex2mathml``), so that Markdown does not read the TeX's
    underscores and backslashes."""
    from latex2mathml.converter import convert

    found: dict[str, str] = {}

    def sub(m: re.Match) -> str:
        tex, display = (m.group(1), "block") if m.group(1) is not None else (m.group(2), "inline")
        key = f"smcspomath{len(found)}x"
        found[key] = convert(tex.strip(), display=display)
        return f"\n\n{key}\n\n" if display == "block" else key

    parts = _CODE.split(md)
    parts[::2] = [_MATH.sub(sub, part) for part in parts[::2]]
    return "".join(parts), found


def _toc_html(tokens: list[dict]) -> str:
    def items(ts: list[dict]) -> str:
        return "".join(f'<li><a href="#{t["id"]}">{t["name"]}</a>'
                       + (f"<ul>{items(t['children'])}</ul>" if t["children"] else "")
                       + "</li>" for t in ts)

    return f'<nav class="toc"><div><strong>Contents</strong><ul>{items(tokens)}</ul></div></nav>'


def report_html(md: str, images: dict[str, bytes], title: str | None = None) -> str:
    """A self-contained HTML page of a report written in Markdown (``reproduce``'s and
    any other's): the Markdown rendered by Python-Markdown (``tables``, ``toc``), each
    figure it names embedded as a base64 PNG ``data:`` URI from ``images`` (file name ->
    bytes), and

    - a table of contents of its ``##`` and ``###`` sections, after the section
      ``## Summary`` when the report opens with one (else before the first ``##``);
    - every table in a box that scrolls sideways if its wrapped cells still do not fit,
      so that the page itself never runs off the right edge;
    - ``$...$`` and ``$$...$$`` (TeX, outside code) as MathML (``latex2mathml``), which
      browsers lay out natively: the page loads nothing, no script and no font.

    ``title``: the page's title; by default the text of its first ``#`` heading.
    """
    import markdown

    def embed(m: re.Match) -> str:
        data = base64.b64encode(images[m.group(2)]).decode("ascii")
        return f"![{m.group(1)}](data:image/png;base64,{data})"

    text, maths = _math_to_mathml(_IMAGE.sub(embed, md))
    conv = markdown.Markdown(extensions=["tables", "toc"], output_format="html",
                             extension_configs={"toc": {"toc_depth": "2-3"}})
    body = conv.convert(text)
    for key, mathml in maths.items():
        body = body.replace(f"<p>{key}</p>", mathml).replace(key, mathml)
    body = body.replace("<table>", '<div class="table-wrap"><table>').replace(
        "</table>", "</table></div>")
    tokens = [t for top in conv.toc_tokens for t in (top["children"] if top["level"] == 1
                                                       else [top])]
    h2 = [m.start() for m in re.finditer(r"<h2[ >]", body)]
    if h2 and tokens:
        summary = tokens[0]["id"] == "summary" and len(h2) > 1
        at = h2[1] if summary else h2[0]
        body = body[:at] + _toc_html(tokens[1:] if summary else tokens) + "\n" + body[at:]
    h1 = re.search(r"<h1[^>]*>(.*?)</h1>", body, re.S)
    title_text = (html.escape(title) if title is not None
                  else re.sub(r"<[^>]+>", "", h1.group(1)) if h1 else "smcspo report")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{title_text}</title><style>{_STYLE}</style></head><body>\n{body}\n"
            "</body></html>\n")


def referenced_figures(md: str) -> list[str]:
    """The figure files a report names (``![..](figNN.png)``)."""
    return [m.group(2) for m in _IMAGE.finditer(md)]
