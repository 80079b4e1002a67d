#!/usr/bin/env python3
"""Plot the results of `kerb compare`: every algorithm's learning curves over several seeds.

Called as `python3 scripts/plot_compare.py DIR` (kerb compare runs it on its --out DIR; it can
also be run alone on a finished DIR). Needs only the standard library, numpy and matplotlib.

Reads:
  DIR/summary.json  an object with at least "task" ("lane_keeping" or "intersection"),
                    "algorithms" (e.g. ["pcpo", "cpo", "ppo"]: the legend order) and
                    "risk_limit" (a number, or null for none); "seeds" (a list) and "epochs"
                    are used when present. Other keys are ignored.
  DIR/curves.csv    comma-separated, header row, one row per (algorithm, epoch):
                    algorithm,epoch,runs, then C_mean,C_std,C_min,C_max for every numeric
                    column C of the runs' progress.csv (statistics over the seeds; "nan" where
                    no run had a finite value; runs = the runs that reached that epoch).
                    Used: mean_return, risk_estimate and, for lane_keeping, eval_abs_lateral_m
                    and violations, for intersection, violations_per_episode and success_rate
                    (_mean, _min, _max).

Writes into DIR/figures/ (each PNG first to a temporary name, then renamed):
  lane_keeping   deviation.png, risk.png, return.png, violations.png, compare.png
  intersection   collisions.png, risk.png, return.png, success.png, compare.png
Every panel: x = epoch, one colour per algorithm (PCPO red, CPO blue, PPO green, TRPO purple, PPO-Lag
orange, TRPO-Lag brown, PID-Lag pink; others from a spare list). The solid line
is the trailing mean over W epochs of the per-epoch mean over seeds (epoch e: the mean of the
finite means of epochs e - W + 1 .. e), with W = max(1, round(E / 50)) for runs of E epochs: 100
epochs are smoothed over 2, 1500 over 30, fewer than 75 not at all. Beneath it, faintly, the raw
per-epoch band from the minimum to the maximum over seeds. Epochs with no finite value in the
window break the line. Every legend's title says what the line and the band are. The lane-keeping panels are the evaluation's
mean |d|, the risk estimate with its safe limit, the learners' return and their lane departures
per epoch; the intersection's are the learners' collisions per episode (violations_per_episode),
the risk estimate, the return and the learners' success rate (success_rate: the share of their
episodes that ended with all three past and no collision; the evaluation's eval_success_rate, a
few episodes per epoch, is left out: the final policies' success rate over many episodes is in
summary.md). compare.png holds all four panels of the task with one shared legend. Prints the
window, then one line per figure written.

Exits with status 2 and a message naming the file (and the column or key) if DIR, curves.csv
or summary.json is missing or malformed or a needed column is absent; with status 1 if a figure
cannot be written or matplotlib is missing.
"""
import argparse
import csv
import json
import math
import os
import sys

try:
    import matplotlib
except ImportError:
    sys.exit(f"plot_compare: error: {sys.executable} cannot import matplotlib "
             "(install it with ./install-deps.sh)")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
from matplotlib import ticker  # noqa: E402
import numpy as np  # noqa: E402

DPI = 120
SINGLE_SIZE = (6.4, 4.0)  # inches, one panel
BAND_ALPHA = 0.12  # the raw min-to-max band, faint beneath the smoothed line
SMOOTHING_EPOCHS = 50  # the trailing window is the number of epochs / this, rounded (at least 1)
RETURN_LINTHRESH = 1.0  # |return| below this is drawn linearly on the symlog axis
COLOURS = {"pcpo": "tab:red", "cpo": "tab:blue", "ppo": "tab:green", "trpo": "tab:purple", "ppo-lag": "tab:orange",
           "trpo-lag": "tab:brown", "pid-lag": "tab:pink"}
SPARE_COLOURS = ["tab:olive", "tab:cyan", "tab:gray", "gold", "black"]
TASK_NAMES = {"lane_keeping": "Lane keeping", "intersection": "Intersection"}


class InputError(Exception):
    """A missing or malformed input file; reported as 'file: problem', exit status 2."""


class Panel:
    """One learning-curve panel: a curves.csv column and how to draw it."""

    def __init__(self, name, column, title, ylabel, scale="linear", limit=False, unit_range=False):
        self.name = name            # file stem of the single-panel figure
        self.column = column        # progress column C; curves.csv has C_mean, C_min, C_max
        self.title = title
        self.ylabel = ylabel
        self.scale = scale          # "linear" or "symlog"
        self.limit = limit          # draw the risk limit as a dashed line
        self.unit_range = unit_range  # a rate in [0, 1]


RISK = Panel("risk", "risk_estimate", "risk estimate (learners)", "risk estimate J_risk",
             limit=True)
RETURN = Panel("return", "mean_return", "episode return (learners)",
               "mean episode return", scale="symlog")
PANELS = {
    "lane_keeping": [
        Panel("deviation", "eval_abs_lateral_m", "lateral deviation (mean-action evaluation)",
              "mean |lateral deviation| (m)"),
        RISK,
        RETURN,
        Panel("violations", "violations", "lane departures (learners)",
              "lane departures per epoch (learners)"),
    ],
    "intersection": [
        Panel("collisions", "violations_per_episode", "collisions (learners)",
              "collisions per episode (learners)", unit_range=True),
        RISK,
        RETURN,
        Panel("success", "success_rate", "success rate (learners)",
              "share of the learners' episodes with all three past", unit_range=True),
    ],
}


def warn(message):
    print(f"plot_compare: warning: {message}", file=sys.stderr)


# ---------------------------------------------------------------------------------------------
# Inputs


def read_summary(path):
    """The task, the algorithms (lower case, in order), the risk limit (or None) and the seeds
    and epochs (or None) of summary.json."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: file is missing")
    with open(path, encoding="utf-8") as f:
        try:
            summary = json.load(f)
        except json.JSONDecodeError as e:
            raise InputError(f"{path}: not valid JSON ({e})")
    if not isinstance(summary, dict):
        raise InputError(f"{path}: the top level is not a JSON object")
    for key in ("task", "algorithms", "risk_limit"):
        if key not in summary:
            raise InputError(f"{path}: missing key \"{key}\"")
    task = summary["task"]
    if task not in PANELS:
        raise InputError(f"{path}: key \"task\" is {json.dumps(task)}; expected one of "
                         f"{', '.join(json.dumps(t) for t in PANELS)}")
    algorithms = summary["algorithms"]
    if (not isinstance(algorithms, list) or not algorithms
            or not all(isinstance(a, str) and a.strip() for a in algorithms)):
        raise InputError(f"{path}: key \"algorithms\" is not a non-empty list of names")
    algorithms = [a.strip().lower() for a in algorithms]
    if len(set(algorithms)) != len(algorithms):
        raise InputError(f"{path}: key \"algorithms\" names an algorithm twice")
    limit = summary["risk_limit"]
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, (int, float))
                              or not math.isfinite(limit)):
        raise InputError(f"{path}: key \"risk_limit\" is {json.dumps(limit)}, not a number")
    seeds = summary.get("seeds")
    if seeds is not None and not isinstance(seeds, list):
        raise InputError(f"{path}: key \"seeds\" is not a list")
    epochs = summary.get("epochs")
    if epochs is not None and (isinstance(epochs, bool) or not isinstance(epochs, int)):
        raise InputError(f"{path}: key \"epochs\" is {json.dumps(epochs)}, not an integer")
    return task, algorithms, (None if limit is None else float(limit)), seeds, epochs


def to_float(text, path, line, column):
    text = (text or "").strip()
    try:
        return float(text) if text else math.nan
    except ValueError:
        raise InputError(f"{path}: line {line}, column {column}: '{text}' is not a number")


def read_curves(path, columns):
    """{algorithm: {"epoch": array, "runs": array, C: (mean, min, max) arrays}} for the progress
    columns `columns`, rows sorted by epoch; algorithms in order of first appearance."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: file is missing")
    needed = ["algorithm", "epoch", "runs"] + [f"{c}_{s}" for c in columns
                                               for s in ("mean", "min", "max")]
    rows = {}
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader, [])]
        if not header:
            raise InputError(f"{path}: empty file (no header row)")
        missing = [c for c in needed if c not in header]
        if missing:
            raise InputError(f"{path}: missing column(s) {', '.join(missing)}")
        index = {c: header.index(c) for c in needed}
        for record in reader:
            line = reader.line_num
            if not record or all(not v.strip() for v in record):
                continue
            if len(record) != len(header):
                raise InputError(f"{path}: line {line} has {len(record)} fields, the header "
                                 f"{len(header)}")
            algorithm = record[index["algorithm"]].strip().lower()
            if not algorithm:
                raise InputError(f"{path}: line {line}, column algorithm: empty")
            values = {c: to_float(record[index[c]], path, line, c) for c in needed[1:]}
            if not math.isfinite(values["epoch"]):
                raise InputError(f"{path}: line {line}, column epoch: not a finite number")
            seen = rows.setdefault(algorithm, {})
            if values["epoch"] in seen:
                raise InputError(f"{path}: line {line}: a second row for algorithm "
                                 f"{algorithm}, epoch {values['epoch']:g}")
            seen[values["epoch"]] = values
    if not rows:
        raise InputError(f"{path}: no data rows")
    curves = {}
    for algorithm, by_epoch in rows.items():
        ordered = [by_epoch[e] for e in sorted(by_epoch)]
        curve = {"epoch": np.array([r["epoch"] for r in ordered]),
                 "runs": np.array([r["runs"] for r in ordered])}
        for c in columns:
            curve[c] = tuple(np.array([r[f"{c}_{s}"] for r in ordered])
                             for s in ("mean", "min", "max"))
        curves[algorithm] = curve
    return curves


def order_algorithms(listed, curves, curves_path, summary_path):
    """The algorithms to draw: summary.json's order, then any others found in curves.csv."""
    for a in listed:
        if a not in curves:
            warn(f"{curves_path}: no rows for algorithm {a} (listed in {summary_path}); "
                 "it is left out")
    extra = [a for a in curves if a not in listed]
    for a in extra:
        warn(f"{curves_path}: algorithm {a} is not listed in {summary_path}; drawn after the "
             "others")
    return [a for a in listed if a in curves] + extra


# ---------------------------------------------------------------------------------------------
# Drawing


def colours(algorithms):
    """One fixed colour per algorithm: the known three always the same, others from a spare list."""
    spare = iter(SPARE_COLOURS * (1 + len(algorithms) // len(SPARE_COLOURS)))
    return {a: COLOURS.get(a) or next(spare) for a in algorithms}


def plural(n, word):
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def legend_label(algorithm, curve, seeds):
    """'PCPO (5 seeds)'; '(2 of 3 seeds)' if fewer runs than seeds; ', 2 from epoch 71' if some
    runs stopped early."""
    finite = np.isfinite(curve["runs"])
    runs, epochs = curve["runs"][finite], curve["epoch"][finite]
    n = int(runs.max()) if runs.size else (len(seeds) if seeds else 0)
    planned = len(seeds) if seeds else None
    count = f"{n} of {plural(planned, 'seed')}" if planned and 0 < n < planned else \
        plural(n, "seed")
    fewer = np.nonzero(runs < n)[0]
    if fewer.size and runs.size:
        count += f", {int(runs[fewer[0]])} from epoch {epochs[fewer[0]]:g}"
    return f"{algorithm.upper()} ({count})"


def trailing_window(epochs):
    """The trailing mean's width for runs of `epochs` epochs: max(1, round(epochs / 50)), halves
    rounded up."""
    return max(1, int(math.floor(epochs / SMOOTHING_EPOCHS + 0.5)))


def trailing_mean(values, window):
    """Entry k: the mean of the finite values among values[k - window + 1 .. k] (fewer at the
    start); nan when there is none."""
    finite = np.isfinite(values)
    sums = np.concatenate(([0.0], np.cumsum(np.where(finite, values, 0.0))))
    counts = np.concatenate(([0], np.cumsum(finite)))
    hi = np.arange(1, values.size + 1)
    lo = np.maximum(hi - window, 0)
    n = counts[hi] - counts[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (sums[hi] - sums[lo]) / np.maximum(n, 1), math.nan)


def isolated(mask):
    """The True entries of `mask` with no True neighbour (a line cannot show them)."""
    before = np.concatenate(([False], mask[:-1]))
    after = np.concatenate((mask[1:], [False]))
    return mask & ~before & ~after


def spans_decades(values):
    """Whether |values| span more than a factor 10 beyond the linear threshold (symlog then helps;
    within a decade it would show no tick labels)."""
    magnitudes = [max(abs(v), RETURN_LINTHRESH) for v in values]
    return bool(magnitudes) and max(magnitudes) > 10.0 * min(magnitudes)


def draw_panel(ax, panel, task, algorithms, curves, palette, labels, limit, window):
    """Draws one panel, each algorithm's line a trailing mean over `window` epochs; returns its
    legend handles (lines, and the safe limit if drawn)."""
    handles = []
    any_data = False
    values = []  # every finite value drawn, to choose the y scale
    epochs = np.unique(np.concatenate([curves[a]["epoch"] for a in algorithms]))
    for rank, algorithm in enumerate(algorithms):
        curve = curves[algorithm]
        x = curve["epoch"]
        # One epoch: the algorithms' points side by side rather than on top of each other.
        dodge = 0.08 * (rank - (len(algorithms) - 1) / 2) if epochs.size == 1 else 0.0
        raw_mean, lo, hi = curve[panel.column]
        mean = trailing_mean(raw_mean, window)
        colour = palette[algorithm]
        z = 3 + len(algorithms) - rank  # the first-listed algorithm on top
        band = np.isfinite(lo) & np.isfinite(hi)
        if band.any():
            ax.fill_between(x, np.where(band, lo, 0.0), np.where(band, hi, 0.0), where=band,
                            color=colour, alpha=BAND_ALPHA, linewidth=0, zorder=z - 0.5)
        (line,) = ax.plot(x, mean, color=colour, linewidth=1.6, label=labels[algorithm],
                          zorder=z)
        handles.append(line)
        # Points with no finite neighbour: a marker, and the min-max range as an error bar.
        alone = isolated(np.isfinite(mean))
        if alone.any():
            ax.plot(x[alone] + dodge, mean[alone], linestyle="none", marker="o", markersize=4,
                    color=colour, zorder=z)
        alone_band = isolated(band)
        if alone_band.any():
            ax.vlines(x[alone_band] + dodge, lo[alone_band], hi[alone_band], color=colour,
                      alpha=0.5, linewidth=3, zorder=z - 0.5)
        any_data = any_data or np.isfinite(mean).any() or band.any()
        for v in (mean, lo, hi):
            values.extend(v[np.isfinite(v)].tolist())
    if panel.limit and limit is not None:
        handles.append(ax.axhline(limit, color="black", linestyle="--", linewidth=1.2,
                                  label="safe limit", zorder=2))
    if not any_data:
        ax.text(0.5, 0.5, "no finite values", ha="center", va="center", transform=ax.transAxes,
                color="0.4")
    ylabel = panel.ylabel
    if panel.scale == "symlog" and spans_decades(values):
        ax.set_yscale("symlog", linthresh=RETURN_LINTHRESH)
        ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ylabel += " (symlog scale)"
    if panel.unit_range:
        ax.set_ylim(-0.03, 1.03)
    if epochs.size == 1:  # one epoch: a readable axis around it
        ax.set_xlim(epochs[0] - 1, epochs[0] + 1)
    ax.xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
    ax.set(title=f"{TASK_NAMES[task]}: {panel.title}", xlabel="epoch", ylabel=ylabel)
    ax.grid(True, which="major", alpha=0.3)
    return handles


def save(fig, directory, name):
    """Writes the figure to a temporary name in `directory`, then renames it into place."""
    path = os.path.join(directory, name)
    tmp = os.path.join(directory, f".{name}.{os.getpid()}.tmp")
    try:
        fig.savefig(tmp, dpi=DPI, format="png")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)
    print(f"plot_compare: wrote {path}")


def band_note(window, several):
    """The legend title: what the line and the band are."""
    line = (f"line: trailing mean over {plural(window, 'epoch')} (epochs / {SMOOTHING_EPOCHS}) of "
            "the mean over seeds" if window > 1 else "line: mean over seeds")
    return f"{line}; band: min to max over seeds" if several else f"{line}; one seed: no band"


def plot_all(directory, task, algorithms, curves, limit, seeds, epochs):
    palette = colours(algorithms)
    labels = {a: legend_label(a, curves[a], seeds) for a in algorithms}
    several = any(np.nanmax(curves[a]["runs"], initial=0) > 1 for a in algorithms)
    length = max(curves[a]["epoch"].size for a in algorithms)
    window = trailing_window(length)
    print(f"plot_compare: line = trailing mean over {plural(window, 'epoch')} "
          f"({length} epochs / {SMOOTHING_EPOCHS}, rounded)")
    note = band_note(window, several)
    panels = PANELS[task]
    for panel in panels:
        fig, ax = plt.subplots(figsize=SINGLE_SIZE)
        handles = draw_panel(ax, panel, task, algorithms, curves, palette, labels, limit, window)
        ax.legend(handles=handles, fontsize="small", title=note.replace("; ", ";\n"),
                  title_fontsize="x-small", loc="best")
        fig.tight_layout()
        save(fig, directory, f"{panel.name}.png")

    fig, axes = plt.subplots(2, 2, figsize=(2 * SINGLE_SIZE[0], 2 * SINGLE_SIZE[1] + 0.5),
                             squeeze=False)
    handles = []
    for ax, panel in zip(axes.flat, panels):
        for h in draw_panel(ax, panel, task, algorithms, curves, palette, labels, limit, window):
            if h.get_label() not in [k.get_label() for k in handles]:
                handles.append(h)
    runs = " vs ".join(a.upper() for a in algorithms)
    detail = [plural(len(seeds), "seed") if seeds else "",
              plural(epochs, "epoch") if epochs else ""]
    detail = ", ".join(d for d in detail if d)
    fig.suptitle(f"{TASK_NAMES[task]}: {runs}" + (f" ({detail})" if detail else ""))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize="small",
               title=note, title_fontsize="x-small", frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    save(fig, directory, "compare.png")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", help="the --out directory of kerb compare")
    directory = parser.parse_args().dir
    summary_path = os.path.join(directory, "summary.json")
    curves_path = os.path.join(directory, "curves.csv")
    try:
        if not os.path.isdir(directory):
            raise InputError(f"{directory}: not a directory")
        # Both inputs are read and checked before anything is drawn.
        task, listed, limit, seeds, epochs = read_summary(summary_path)
        columns = list(dict.fromkeys(p.column for p in PANELS[task]))
        curves = read_curves(curves_path, columns)
        algorithms = order_algorithms(listed, curves, curves_path, summary_path)
    except (InputError, OSError, UnicodeDecodeError, csv.Error) as e:
        print(f"plot_compare: error: {e}", file=sys.stderr)
        return 2
    try:
        figures = os.path.join(directory, "figures")
        os.makedirs(figures, exist_ok=True)
        plot_all(figures, task, algorithms, curves, limit, seeds, epochs)
    except OSError as e:
        print(f"plot_compare: error: cannot write the figures: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
