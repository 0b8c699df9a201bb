"""``ringbox reproduce``: run an experiment's runs (``sweep``), measure them
(``summary.summarize``), compare with the paper and write the report.

The report directory gets ``report.md`` (the comparison table, the paper's statements as
computed checks, the rows that disagree, the runs and their cost), ``results.json`` (a flat
list, one object per (run, quantity): experiment, quantity, params, paper, paper_err, salo,
value, value_err, ratio, within, quick, plus run, salo_err, source), ``summaries.json`` (every
run's full summary) and the figures: ``<quantity>.png`` (ringbox against the paper and Salo,
with error bars) and ``timeseries.png`` (vx_rms(t) of every run).

``value_err`` is the fluctuation (standard deviation) of the series after the averaging start,
as the paper's error bars are. ``within`` judges the two *means*: |value - paper| <=
WITHIN_SIGMAS sqrt(value_err_mean^2 + paper_err_mean^2), with ``value_err_mean`` ringbox's error
of the mean (from the autocorrelation time: of the timeseries, or of the snapshot series) and
``paper_err_mean`` the paper's, which the paper does not give: it is assumed to be the paper's
fluctuation times ringbox's ratio of error of the mean to fluctuation for the same quantity (the
same length and sampling of run), and 0 where the paper gives no error; None when either value
is missing. ``within_fluct`` keeps the older rule on the fluctuations, |value - paper| <=
sqrt(paper_err^2 + value_err^2), for comparison.
"""

from __future__ import annotations

import datetime
import json
import math
import textwrap
from pathlib import Path

from .. import __version__
from ..core import units
from ..core.config import DEFAULT_GRAVITY, DEFAULT_INTEGRATOR, RingConfig
from ..tools.sweep import Task, sweep, wall_record
from .experiments import PAPER, Check, Experiment

# summary key of each compared quantity's fluctuation (or a function of the summary)
FLUCT = {
    "vx_rms": lambda s: s.get("vx_rms_fluct"),
    "local_vx_rms": lambda s: s.get("local_vx_rms_fluct"),
    "spectrum_peak_period": lambda s: s.get("spectrum_peak_err"),
    # lambda_un = 2 v^2 / (G Sigma): its relative fluctuation is twice the velocity's
    "lambda_un": lambda s: _scaled(s, "lambda_un", "vx_rms", "vx_rms_fluct"),
    "lambda_un_local": lambda s: _scaled(s, "lambda_un_local", "local_vx_rms",
                                         "local_vx_rms_fluct"),
}
# summary key of each compared quantity's error of the mean (or a function of the summary);
# the spectral peak's error is its half width (the resolution of the period), not a spread
ERR_MEAN = {
    "vx_rms": lambda s: s.get("vx_rms_err"),
    "local_vx_rms": lambda s: s.get("local_vx_rms_err"),
    "spectrum_peak_period": lambda s: s.get("spectrum_peak_err"),
    "lambda_ob": lambda s: s.get("lambda_ob_err"),
    "lambda_un": lambda s: _scaled(s, "lambda_un", "vx_rms", "vx_rms_err"),
    "lambda_un_local": lambda s: _scaled(s, "lambda_un_local", "local_vx_rms",
                                         "local_vx_rms_err"),
}
# two combined errors of the means: a real agreement fails 1 time in 20
WITHIN_SIGMAS = 2.0
# --no-run measures a partial run only from this fraction of its end on: a shorter series is
# mostly relaxation (Table 1's MSER starts reach 17 of 40 orbits) and would mislead the checks
PARTIAL_MIN_FRACTION = 0.5
TITLE_WIDTH = 80  # characters per line of a figure's title
UNITS = {"vx_rms": "r_h Omega", "local_vx_rms": "r_h Omega", "spectrum_peak_period": "t_K",
         "lambda_ob": "r_h", "lambda_un": "r_h", "lambda_un_local": "r_h"}


def _bracket(err) -> str:
    return "" if err is None else f" [{err:.2g}]"


def _scaled(s, key, v, dv):
    if None in (s.get(key), s.get(v), s.get(dv)) or not s[v]:
        return None
    return 2.0 * s[key] * s[dv] / s[v]


def default_out(exp: Experiment) -> Path:
    # runs with another method than the default one go to a directory named after it
    default = (DEFAULT_GRAVITY, DEFAULT_INTEGRATOR)
    method = exp.method or "-".join(dict.fromkeys(
        r.config.gravity + "-" + r.config.integrator for r in exp.runs
        if (r.config.gravity, r.config.integrator) != default))
    return Path("runs") / "reproduction" / "-".join(
        x for x in (exp.name, method, "quick" if exp.quick else "") if x)


def tasks(exp: Experiment, out: Path) -> list[Task]:
    """One task per run file: a row of several seeds has one file per seed."""
    return [Task(stem, Path(out) / f"{stem}.h5", inputs) for stem, _, inputs in exp.files()]


def adopt_carried(exp: Experiment, out: Path) -> list[str]:
    """Copy in, from the repository's docs/carried/ (core/carry.py), the run files of ``exp``
    missing from ``out`` (a new machine); returns their names. An existing file is never
    replaced."""
    from ..core import carry

    return [t.name for t in tasks(exp, out) if carry.adopt(t.path) == "copied"]


def compare(value, value_err, paper, paper_err,
            sigmas: float = 1.0) -> tuple[float | None, bool | None]:
    """(ratio value / paper, |value - paper| <= sigmas x the combined error), None where
    undefined; a missing error counts as 0."""
    if value is None or paper is None:
        return None, None
    ratio = value / paper if paper else None
    bound = sigmas * math.hypot(paper_err or 0.0, value_err or 0.0)
    return ratio, abs(value - paper) <= bound


def paper_error_of_mean(paper_err, value_err, value_err_mean) -> float | None:
    """The paper's error of the mean, assumed: its fluctuation times ringbox's ratio of error of
    the mean to fluctuation (see the module docstring); None without a paper error."""
    if paper_err is None:
        return None
    if not value_err or value_err_mean is None:
        return None
    return paper_err * value_err_mean / value_err


def results(exp: Experiment, summaries: dict) -> list[dict]:
    """The flat results.json list: one object per (run, quantity). A row of several seeds
    has their means, its error of the mean the seeds' spread (summary.ensemble_summary), and
    ``n_seeds`` and ``seed_values``; the paper's, one run's, is assumed from one run's error of
    the mean, the spread itself (sqrt(n_seeds) times the ensemble's)."""
    rows = []
    for r in exp.runs:
        s = summaries[r.name]
        k = s.get("n_seeds", 1)
        for q in exp.quantities:
            ref = r.paper.get(q)
            value = s.get(q)
            value_err = FLUCT[q](s) if q in FLUCT else None
            value_err_mean = ERR_MEAN[q](s) if q in ERR_MEAN else None
            paper = ref.value if ref else None
            paper_err = ref.err if ref else None
            one_run = None if value_err_mean is None else value_err_mean * math.sqrt(k)
            paper_err_mean = paper_error_of_mean(paper_err, value_err, one_run)
            ratio, within = compare(value, value_err_mean, paper, paper_err_mean,
                                    WITHIN_SIGMAS)
            _, within_fluct = compare(value, value_err, paper, paper_err)
            rows.append({"experiment": exp.name, "run": r.name, "quantity": q,
                         "params": r.params, "paper": paper, "paper_err": paper_err,
                         "paper_err_mean": paper_err_mean,
                         "salo": ref.salo if ref else None,
                         "salo_err": ref.salo_err if ref else None,
                         "source": ref.source if ref else None, "value": value,
                         "value_err": value_err, "value_err_mean": value_err_mean,
                         "ratio": ratio, "within": within, "within_fluct": within_fluct,
                         "quick": exp.quick, "n_seeds": k,
                         "seed_values": {stem: x.get(q) for stem, x in s["seeds"].items()}
                         if "seeds" in s else None})
    return rows


def check(exp: Experiment, out: Path) -> dict[str, str]:
    """{run: 'missing' | 'partial' | 'finished'} of the files in ``out``; MismatchError (a
    ConfigError) when one of them holds another configuration."""
    from ..tools.sweep import status

    return {t.name: status(t.path, RingConfig(**t.inputs)) for t in tasks(exp, out)}


def run_experiment(exp: Experiment, out: Path, *, scheduler=None, n_workers=None,
                   progress=True) -> dict:
    """Bring every run file of ``exp`` in ``out`` to its end; returns the sweep's results."""
    label = f"ringbox reproduce {exp.name}" if progress is True else progress
    return sweep(tasks(exp, Path(out)), scheduler=scheduler, n_workers=n_workers, progress=label)


def measure(exp: Experiment, out: Path, names=None) -> dict:
    """{row: summary} from the run files ``names`` (stems; default all): a row of several seeds
    gets the ensemble of those of its files measured (summary.ensemble_summary), a row with
    none an empty dict."""
    from .summary import ensemble_summary, summarize

    names = [stem for stem, _, _ in exp.files()] if names is None else names
    out_rows = {}
    for r in exp.runs:
        got = {stem: summarize(Path(out) / f"{stem}.h5", exp.t_min_orbits,
                               t_min_floor_orbits=exp.t_min_floor_orbits)
               for stem, _ in r.files() if stem in names}
        out_rows[r.name] = ensemble_summary(got) if got else {}
    return out_rows


def file_summaries(exp: Experiment, summaries: dict) -> dict:
    """{run file stem: its own summary} from ``measure``'s rows ({} where not measured)."""
    out = {}
    for stem, r, _ in exp.files():
        s = summaries.get(r.name) or {}
        out[stem] = s["seeds"].get(stem, {}) if "seeds" in s else (s if stem == r.name else {})
    return out


def write_report(exp: Experiment, out: Path, report_dir: Path | None = None, *,
                 partial: bool = False) -> Path:
    """Measure the finished run files of ``exp`` in ``out``; write the report into
    ``report_dir`` (default ``out``); returns the path of report.md.

    Runs not finished (only with ``ringbox reproduce --no-run``) have empty rows, or with
    ``partial`` the rows of what they hold so far (resumed or still being made), and the
    report says which and how far they are.
    """
    from ..core.runfile import open_run
    from ..tools.sweep import reached

    out = Path(out)
    report_dir = Path(report_dir or out)
    report_dir.mkdir(parents=True, exist_ok=True)
    state = check(exp, out)
    ends = {k: reached(open_run(out / f"{k}.h5")) / units.T_ORBIT for k, v in state.items()
            if v == "partial"}
    use = [k for k, v in state.items() if v == "finished" or (
        partial and ends.get(k, 0) >= PARTIAL_MIN_FRACTION * exp.row_of(k).config.orbits
        * (1 - 1e-9))]
    summaries = measure(exp, out, use)
    rows = results(exp, summaries)
    for row in rows:
        stems = [stem for stem, _ in exp.run(row["run"]).files()]
        states = {state[stem] for stem in stems}
        row["status"] = states.pop() if len(states) == 1 else "partial"
        reached_orbits = [ends[stem] for stem in stems if stem in ends]
        if reached_orbits:
            row["reached_orbits"] = min(reached_orbits)
    checks = exp.checks(exp, summaries) if exp.checks else []
    (report_dir / "results.json").write_text(json.dumps(rows, indent=1, allow_nan=False) + "\n")
    (report_dir / "summaries.json").write_text(json.dumps(summaries, indent=1,
                                                          allow_nan=False) + "\n")
    figures = _figures(exp, out, report_dir, summaries, rows)
    where = f"--out {out}" + ("" if report_dir == out else f" --report-dir {report_dir}")
    text = _markdown(exp, out, where, summaries, rows, checks, figures, state, ends)
    path = report_dir / "report.md"
    path.write_text(text)
    return path


# --- report.md ----------------------------------------------------------------------------------


def _fmt(v, digits=4) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.3g}" if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e5) else f"{v:.{digits}g}"
    return str(v)


def _pm(v, e) -> str:
    return _fmt(v) if e is None or v is None else f"{_fmt(v)} ± {_fmt(e, 3)}"


def _params(p: dict) -> str:
    return ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in p.items())


def _run_table(exp: Experiment, out: Path, summaries: dict, ends: dict) -> list[str]:
    from ..core.runfile import open_run

    lines = ["| run | N | tau | epsilon | r_h/2r_p | box (r_h) | orbits | averaged from (t_K) | "
             "deepest overlap | steps/orbit | wall (s) | s/orbit |", "|" + "---|" * 12]
    per_file = file_summaries(exp, summaries)
    for name, _, inputs in exp.files():
        cfg, s = RingConfig(**inputs), per_file[name]
        if not s:
            lines.append(f"| {name} | {cfg.n} | {cfg.tau:.4g} | {cfg.epsilon:g} | "
                         f"{cfg.rh_ratio:g} | {cfg.lx:.4g} x {cfg.ly:.4g} | {cfg.orbits:g} | "
                         "not finished |" + " — |" * 4)
            continue
        ts = open_run(out / f"{name}.h5").timeseries
        overlap = float(ts.max_overlap.max()) if ts.n_rows and "max_overlap" in ts else None
        steps = (float(ts.n_steps[-1]) / (ts.t[-1] / units.T_ORBIT)
                 if ts.n_rows and "n_steps" in ts and ts.t[-1] > 0 else None)
        record = wall_record(out / f"{name}.h5")
        done = ends.get(name, cfg.orbits)
        orbits = f"{cfg.orbits:g}" if name not in ends else f"{done:.4g} of {cfg.orbits:g}"
        wall, per_orbit = "—", "—"
        if record is not None:
            seconds, made = record
            wall = _fmt(seconds)
            if made is not None and made < done * (1 - 1e-6):  # killed calls left no line
                wall += f" ({made:.3g} of {done:.4g} orbits)"
            covered = made if made is not None else done
            per_orbit = f"{seconds / covered:.3g}" if covered else "—"
        lines.append(
            f"| {name} | {cfg.n} | {cfg.tau:.4g} | {cfg.epsilon:g} | {cfg.rh_ratio:g} | "
            f"{cfg.lx:.4g} x {cfg.ly:.4g} | {orbits} | {_fmt(s.get('t_min'), 3)} | "
            f"{'—' if overlap is None else f'{overlap:.2%}'} | "
            f"{'—' if steps is None else f'{steps:.0f}'} | {wall} | {per_orbit} |")
    return lines


def _markdown(exp, out, where, summaries, rows, checks: list[Check], figures, state,
              ends) -> str:
    cmd = " ".join(x for x in ("ringbox reproduce", exp.name, exp.command) if x)
    lines = [f"# {exp.title}", ""]
    if exp.quick:
        lines += ["**QUICK REPORT** (`--quick`): shorter runs with fewer particles; its numbers "
                  "test the machinery, they do not reproduce the paper.", ""]
    unfinished = {k: v for k, v in state.items() if v != "finished"}
    if unfinished:
        cmd += " --no-run"
        said = []
        measured = file_summaries(exp, summaries)
        for k, v in unfinished.items():
            end = exp.row_of(k).config.orbits
            said.append(f"{k}: {v}" + (f", measured up to {ends[k]:.4g} of {end:g} orbits"
                                       if measured[k] else ", not measured" + (
                                           f" (at {ends[k]:.4g} of {end:g} orbits)"
                                           if k in ends else "")))
        lines += [f"**INCOMPLETE REPORT**: {len(unfinished)} of {len(state)} runs are not "
                  f"finished ({'; '.join(said)}). Rows of a run not measured are empty; the "
                  "rows and checks of a partial run are of the part made so far.", ""]
    lines += [f"Made by `{cmd} {where}` with ringbox {__version__} on "
              f"{datetime.date.today().isoformat()}. Paper: {PAPER}; Salo (1995) as the paper "
              "quotes it. Values are time averages after the start given per run; the ± "
              "is the fluctuation (standard deviation) of the series, as the paper's error "
              "bars; [err] is the error of the mean (ringbox's from the autocorrelation time; "
              "the paper's, which it does not give, assumed to be its fluctuation times "
              "ringbox's ratio of error of the mean to fluctuation). `within` judges the means: "
              f"|ringbox - paper| <= {WITHIN_SIGMAS:g} sqrt(err_ringbox² + err_paper²) (a "
              "missing error counts as 0); `fluct` is the older rule on the fluctuations, "
              "|ringbox - paper| <= sqrt(paper_err² + ringbox_err²). A row of several seeds "
              "has the means over its seeds, its ± the seeds' mean fluctuation, its [err] the "
              "seeds' spread, std / sqrt(seeds) (the paper's, one run's, then assumed from the "
              "spread itself).", "",
              "## Comparison with the paper", "",
              "| run | params | quantity | paper [err] | (from) | Salo (1995) | ringbox [err] | "
              "ratio | within | fluct |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        seeds = f" ({row['n_seeds']} seeds)" if row["n_seeds"] > 1 else ""
        lines.append(f"| {row['run']}{seeds} | {_params(row['params'])} | {row['quantity']} | "
                     f"{_pm(row['paper'], row['paper_err'])}{_bracket(row['paper_err_mean'])} "
                     f"| {row['source'] or ''} | {_pm(row['salo'], row['salo_err'])} | "
                     f"{_pm(row['value'], row['value_err'])}{_bracket(row['value_err_mean'])} "
                     f"| {_fmt(row['ratio'], 3)} | {_fmt(row['within'])} | "
                     f"{_fmt(row['within_fluct'])} |")
    compared = [r for r in rows if r["within"] is not None]
    off = [r for r in compared if not r["within"]]
    lines += ["", f"{len(compared) - len(off)} of {len(compared)} compared means lie within "
              f"{WITHIN_SIGMAS:g} combined errors of the means."]
    if off:
        lines += ["", "**Rows that disagree** (outside the combined errors of the means):", ""]
        for r in off:
            bound = WITHIN_SIGMAS * math.hypot(r["paper_err_mean"] or 0.0,
                                               r["value_err_mean"] or 0.0)
            lines.append(f"- {r['run']} {r['quantity']}: ringbox {_fmt(r['value'])}, paper "
                         f"{_fmt(r['paper'])}, difference {r['value'] - r['paper']:+.3g} against "
                         f"{WITHIN_SIGMAS:g} combined errors of the means, {bound:.3g} "
                         f"(ratio {r['ratio']:.3f}).")
    ensembles = [r for r in rows if r["n_seeds"] > 1]
    if ensembles:
        lines += ["", "Seed ensembles, each seed's value:", ""]
        for r in ensembles:
            lines.append(f"- {r['run']} {r['quantity']}: " + ", ".join(
                f"{stem} {_fmt(v)}" for stem, v in r["seed_values"].items()))
    if checks:
        lines += ["", "## The paper's statements, computed", "",
                  "| statement | holds | from |", "|---|---|---|"]
        for c in checks:
            holds = "undecided" if c.holds is None else "yes" if c.holds else "NO"
            lines.append(f"| {c.statement} | {holds} | {c.value} |")
    lines += ["", "## Runs", "", *_run_table(exp, Path(out), summaries, ends), "",
              "Wall times are those spent on each run file as recorded in `<run>.wall` "
              "(all calls added, as made: one numba thread per run beside other work), — "
              "where none was recorded. A call that was killed records nothing: where the "
              "recorded calls made only part of a run, the wall column says which part, and "
              "s/orbit is over that part."]
    if exp.notes:
        lines += ["", "## Notes", ""] + [n if n.startswith("- ") else f"{n}\n" for n in
                                         exp.notes]
    notes = {name: {k: v for k, v in (s.get("notes") or {}).items() if k in exp.quantities}
             for name, s in summaries.items()}
    notes = {name: d for name, d in notes.items() if d}
    if notes:
        lines += ["", "Why some summary values are missing "
                  "(`ringbox.paper.summary.summarize`):", ""]
        for name, d in notes.items():
            for key, why in d.items():
                lines.append(f"- {name} {key}: {why}")
    if figures:
        lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    return "\n".join(lines).replace("\n\n\n", "\n\n") + "\n"


# --- figures ------------------------------------------------------------------------------------


def _figures(exp: Experiment, out: Path, report_dir: Path, summaries: dict, rows) -> list[Path]:
    from .. import plots
    from ..core.runfile import open_run

    figures = []
    xs = [r.params.get(exp.x) for r in exp.runs]
    numeric = all(isinstance(x, int | float) for x in xs)
    positions = xs if numeric else list(range(len(exp.runs)))
    xticks = None if numeric else (positions, [r.name for r in exp.runs])
    by_run = {(row["run"], row["quantity"]): row for row in rows}
    for q in exp.quantities:
        sel = [(p, by_run[(r.name, q)], r) for p, r in zip(positions, exp.runs, strict=True)]
        if all(row["value"] is None and row["paper"] is None for _, row, _ in sel):
            continue
        step = [i for i, (_, _, r) in enumerate(sel) if "numerics" in r.params]
        main = [t for i, t in enumerate(sel) if i not in step]
        x = [p for p, _, _ in main]
        points = [(PAPER, x, [row["paper"] for _, row, _ in main],
                   [row["paper_err"] for _, row, _ in main])]
        if any(row["salo"] is not None for _, row, _ in main):
            points.append(("Salo (1995)", x, [row["salo"] for _, row, _ in main],
                           [row["salo_err"] for _, row, _ in main]))
        points.append(("ringbox" + (" (quick)" if exp.quick else ""), x,
                       [row["value"] for _, row, _ in main],
                       [row["value_err"] for _, row, _ in main]))
        if step:
            points.append(("ringbox, steps halved", [sel[i][0] for i in step],
                           [sel[i][1]["value"] for i in step],
                           [sel[i][1]["value_err"] for i in step]))
        lines = []
        if q == "vx_rms" and numeric and exp.x in ("tau", "n"):
            # Q = 2 (Fig. 3a's dashed line): vx = 2 x 3.36 G Sigma of each row's box
            sig = [units.surface_density(r.config.n, r.config.lx, r.config.ly)
                   for _, _, r in main]
            lines.append(("Q = 2", x, [units.vx_for_q(2.0, s) for s in sig]))
        figures.append(plots.plot_comparison(
            points, report_dir / f"{q}.png", xlabel=exp.x if numeric else "run",
            ylabel=f"{q} [{UNITS.get(q, '')}]", title=textwrap.fill(exp.title, TITLE_WIDTH),
            xticks=xticks, lines=lines))
    series = []
    for name, s in file_summaries(exp, summaries).items():
        if not s:
            continue
        ts = open_run(out / f"{name}.h5").timeseries
        t_min = s.get("t_min")
        series.append((name, ts.t, ts.vx_rms, None if t_min is None else t_min * units.T_ORBIT))
    figures.append(plots.plot_series_overlay(
        series, report_dir / "timeseries.png",
        title=textwrap.fill(f"{exp.title}; vx_rms(t), dotted: start of the averages",
                            TITLE_WIDTH)))
    return figures
