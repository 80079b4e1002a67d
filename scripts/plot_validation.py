#!/usr/bin/env python3
"""Plot the results of `kerb validate`: the 2-DOF bicycle model against the Bullet car.

Called as `python3 scripts/plot_validation.py DIR` (kerb validate runs it on its --out DIR; it
can also be run alone on a finished DIR). Needs only the standard library and matplotlib.

Reads (comma-separated, header row, "nan" allowed; models: bicycle, bullet_slip, bullet_stock
and optionally bicycle_fitted, plotted as found):
  DIR/steady.csv       speed_kmh,target_g,model,radius_m,steer_rad,yaw_rate_rps,
                       lateral_velocity_mps,lateral_accel_g,yaw_rate_gain_1ps,gain_error,
                       path_error_m  (gain_error is a ratio: 0.05 means 5 %)
  DIR/frequency.csv    speed_kmh,frequency_hz,model,yaw_rate_gain_1ps,yaw_rate_phase_deg,
                       lateral_accel_gain_mps2_per_rad,gain_error,phase_error_deg
  DIR/timeseries/<manoeuvre>_<speed>kmh.csv (optional)  t_s, then per model M:
                       M_steer_rad,M_x_m,M_y_m,M_yaw_rad,M_vy_mps,M_r_rps,M_ay_mps2,M_path_error_m

Writes DIR/steady_state_gain.png, DIR/understeer.png, DIR/frequency_response.png and, when
their time series exist, DIR/step_steer.png and DIR/double_lane_change.png. In the steady-state
figures a circle a car did not hold (its measured lateral acceleration more than 10% off the
circle's: it slid out or spun) is a cross at the circle's lateral acceleration, off the curve.

Exits with status 1 and a message naming the file if a required CSV or a needed column is
missing or a value is not a number.
"""
import argparse
import csv
import math
import os
import re
import sys

try:
    import matplotlib
except ImportError:
    sys.exit(f"plot_validation: error: {sys.executable} cannot import matplotlib "
             "(install it with ./install-deps.sh)")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
from matplotlib import ticker  # noqa: E402
import numpy as np  # noqa: E402

G = 9.80665  # m/s^2 per g
HELD_TOLERANCE = 0.10  # a steady-state circle is held when the measured a_y is within 10% of the circle's
DPI = 120
# Drawing order: the Bullet cars first, the (dashed, dotted) linear models on top of them.
STYLES = {
    "bullet_slip": dict(color="tab:blue", linestyle="-"),
    "bullet_stock": dict(color="tab:orange", linestyle="-"),
    "bicycle": dict(color="black", linestyle="--"),
    "bicycle_fitted": dict(color="tab:green", linestyle=":"),
}


class InputError(Exception):
    """A missing or malformed input file; reported as 'file: problem', exit status 1."""


def style(model):
    if model not in STYLES:  # an unexpected model still gets a stable, distinct colour
        STYLES[model] = dict(color=f"C{(len(STYLES) - 1) % 10}", linestyle="-.")
    return dict(STYLES[model], label=model)


def model_order(models):
    known = [m for m in STYLES if m in models]
    return known + sorted(m for m in models if m not in known)


def to_float(text, path, line, column):
    try:
        return float(text) if text.strip() else math.nan
    except ValueError:
        raise InputError(f"{path}: line {line}, column {column}: '{text}' is not a number")


def check_columns(path, header, needed):
    missing = [c for c in needed if c not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}")


def read_table(path, needed, text_columns=("model",)):
    """Rows of a CSV as dicts; numbers as floats. Checks that the `needed` columns exist."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: file is missing")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        header = [h.strip() for h in (reader.fieldnames or [])]
        reader.fieldnames = header
        check_columns(path, header, needed)
        rows = [{c: (row[c] or "").strip() if c in text_columns else
                 to_float(row[c] or "", path, reader.line_num, c) for c in needed}
                for row in reader]
    if not rows:
        raise InputError(f"{path}: no data rows")
    return rows


def read_timeseries(path, per_model):
    """Columns of a time-series CSV as arrays, and the models found in its header."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader, [])]
        data = [[to_float(v, path, reader.line_num, header[i] if i < len(header) else i)
                 for i, v in enumerate(r)] for r in reader if r]
    models = model_order({h[: -len("_steer_rad")] for h in header if h.endswith("_steer_rad")})
    if not models:
        raise InputError(f"{path}: no model columns (<model>_steer_rad) in the header")
    check_columns(path, header, ["t_s"] + [f"{m}_{c}" for m in models for c in per_model])
    if not data or any(len(r) != len(header) for r in data):
        raise InputError(f"{path}: no data rows, or a row whose length differs from the header")
    table = np.array(data)
    return {h: table[:, i] for i, h in enumerate(header)}, models


def kmh(speed):
    return f"{speed:g} km/h"


def save(fig, directory, name):
    fig.tight_layout()
    path = os.path.join(directory, name)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    print(f"plot_validation: wrote {path}")


def grid(rows, cols, width=3.8, height=3.0, sharex="col"):
    return plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False,
                        sharex=sharex)


def label(ax, title, xlabel, ylabel):
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    ax.grid(True, which="both", alpha=0.3)


def by_speed_and_model(rows, sort_column):
    """speeds, models, and {(speed, model): rows sorted by sort_column}."""
    series = {}
    for row in rows:
        series.setdefault((row["speed_kmh"], row["model"]), []).append(row)
    for pts in series.values():
        pts.sort(key=lambda r: r[sort_column])
    return sorted({s for s, _ in series}), model_order({m for _, m in series}), series


def held(row):
    """True when a steady-state point held its circle: the measured lateral acceleration within
    HELD_TOLERANCE of the circle's (a car that slides out or spins ends far off it)."""
    target = row["target_g"]
    return abs(row["lateral_accel_g"] - target) <= HELD_TOLERANCE * abs(target)


def plot_not_held(ax, pts, column, scale, model):
    """The points a car did not hold, at their circle's lateral acceleration, as crosses without a
    line (a curve through them would run back and forth in measured acceleration). True if any."""
    missed = [r for r in pts if not held(r)]
    if missed:
        ax.plot([r["target_g"] for r in missed], [r[column] * scale for r in missed], linestyle="none",
                marker="x", markersize=6, color=style(model)["color"],
                label=f"{model}: circle not held (a_y off by > {HELD_TOLERANCE:.0%})")
    return bool(missed)


def plot_steady(directory, rows):
    speeds, models, series = by_speed_and_model(rows, "target_g")

    def curve(speed, model, column, scale=1.0):  # (measured lateral acceleration, column), held points
        pts = [r for r in series.get((speed, model), []) if held(r)]
        return [r["lateral_accel_g"] for r in pts], [r[column] * scale for r in pts]


    fig, axes = grid(2, len(speeds))
    for j, speed in enumerate(speeds):
        top, bottom = axes[0, j], axes[1, j]
        bottom.axhspan(-5, 5, color="0.85", label="±5 %")
        bottom.axhline(0, color="0.5", linewidth=0.8)
        missed = False
        for m in models:
            top.plot(*curve(speed, m, "yaw_rate_gain_1ps"), marker="o", markersize=4, **style(m))
            pts = series.get((speed, m), [])
            missed |= plot_not_held(top, pts, "yaw_rate_gain_1ps", 1.0, m)
            if m != "bicycle":
                bottom.plot(*curve(speed, m, "gain_error", 100.0), marker="o", markersize=4,
                            **style(m))
                plot_not_held(bottom, pts, "gain_error", 100.0, m)
        if missed:  # the first column's legends name the models; this one also the crosses
            top.legend(fontsize="x-small")
            bottom.legend(fontsize="x-small")
        label(top, f"Steady-state yaw-rate gain, {kmh(speed)}", "", "r/δ [1/s]")
        label(bottom, f"Gain error vs bicycle, {kmh(speed)}", "lateral acceleration [g]",
              "gain error [%]")
    axes[0, 0].legend(fontsize="small")
    axes[1, 0].legend(fontsize="small")
    save(fig, directory, "steady_state_gain.png")

    fig, axes = grid(1, len(speeds), height=3.4, sharex=False)
    for j, speed in enumerate(speeds):
        ax = axes[0, j]
        missed = False
        for m in models:
            ay, steer = curve(speed, m, "steer_rad", 180.0 / math.pi)
            ax.plot(ay, steer, marker="o", markersize=4, **style(m))
            missed |= plot_not_held(ax, series.get((speed, m), []), "steer_rad", 180.0 / math.pi, m)
        if missed:
            ax.legend(fontsize="x-small")
        label(ax, f"Understeer characteristic, {kmh(speed)}", "lateral acceleration [g]",
              "steer angle δ [deg]")
    axes[0, 0].legend(fontsize="small")
    save(fig, directory, "understeer.png")


def plot_frequency(directory, rows):
    speeds, models, series = by_speed_and_model(rows, "frequency_hz")
    fig, axes = grid(2, len(speeds))
    for j, speed in enumerate(speeds):
        for m in models:
            pts = series.get((speed, m), [])
            for i, column in enumerate(["yaw_rate_gain_1ps", "yaw_rate_phase_deg"]):
                axes[i, j].plot([r["frequency_hz"] for r in pts], [r[column] for r in pts],
                                marker="o", markersize=3, **style(m))
        label(axes[0, j], f"Yaw-rate gain, {kmh(speed)}", "", "|r/δ| [1/s]")
        label(axes[1, j], f"Yaw-rate phase, {kmh(speed)}", "steer frequency [Hz]", "phase [deg]")
        for ax in axes[:, j]:
            ax.set_xscale("log")
            ax.xaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 3.0, 5.0)))
            ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    axes[0, 0].legend(fontsize="small")
    save(fig, directory, "frequency_response.png")


def find_timeseries(directory, manoeuvre_pattern):
    """{(manoeuvre match groups..., speed): path} for DIR/timeseries/<manoeuvre>_<speed>kmh.csv."""
    folder = os.path.join(directory, "timeseries")
    found = {}
    for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
        m = re.fullmatch(r"(.+)_(\d+(?:\.\d+)?)kmh\.csv", name)
        man = m and re.fullmatch(manoeuvre_pattern, m.group(1))
        if man:
            found[tuple(float(g) for g in man.groups()) + (float(m.group(2)),)] = \
                os.path.join(folder, name)
    return found


def pick_speeds(speeds, limit=4):
    """All speeds if few; otherwise 50 and 90 km/h (or the slowest and fastest)."""
    if len(speeds) <= limit:
        return speeds
    return [s for s in speeds if s in (50.0, 90.0)] or [speeds[0], speeds[-1]]


def plot_step_steer(directory):
    files = find_timeseries(directory, r"step_steer_(\d+(?:\.\d+)?)g")
    if not files:
        print("plot_validation: no timeseries/step_steer_*g_*kmh.csv; skipping step_steer.png")
        return
    amplitudes = sorted({a for a, _ in files})
    speeds = pick_speeds(sorted({s for _, s in files}))
    fig, axes = grid(2 * len(amplitudes), len(speeds), height=2.6, sharex=False)
    for i, amp in enumerate(amplitudes):
        for j, speed in enumerate(speeds):
            r_ax, ay_ax = axes[2 * i, j], axes[2 * i + 1, j]
            title = f"Step steer {amp:g} g, {kmh(speed)}"
            path = files.get((amp, speed))
            if path is None:  # this cell of the grid was not run
                r_ax.set(title=title, xticks=[], yticks=[])
                r_ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=r_ax.transAxes)
                ay_ax.set_axis_off()
                continue
            cols, models = read_timeseries(path, ["r_rps", "ay_mps2"])
            for m in models:
                r_ax.plot(cols["t_s"], cols[f"{m}_r_rps"], **style(m))
                ay_ax.plot(cols["t_s"], cols[f"{m}_ay_mps2"] / G, **style(m))
            label(r_ax, title, "", "yaw rate r [rad/s]")
            label(ay_ax, "", "time [s]", "lateral accel. [g]")
    axes[0, 0].legend(fontsize="small")
    save(fig, directory, "step_steer.png")


def plot_double_lane_change(directory):
    files = find_timeseries(directory, r"double_lane_change")
    if not files:
        print("plot_validation: no timeseries/double_lane_change_*kmh.csv; "
              "skipping double_lane_change.png")
        return
    speeds = sorted(s for (s,) in files)
    fig, axes = grid(2, len(speeds), width=4.2, height=3.0, sharex=False)
    for j, speed in enumerate(speeds):
        cols, models = read_timeseries(files[(speed,)], ["x_m", "y_m", "r_rps"])
        for m in models:
            axes[0, j].plot(cols[f"{m}_x_m"], cols[f"{m}_y_m"], **style(m))
            axes[1, j].plot(cols["t_s"], cols[f"{m}_r_rps"], **style(m))
        label(axes[0, j], f"Double lane change, {kmh(speed)}: path", "x [m]", "y [m]")
        label(axes[1, j], f"Double lane change, {kmh(speed)}: yaw rate", "time [s]",
              "yaw rate r [rad/s]")
    axes[0, 0].legend(fontsize="small")
    save(fig, directory, "double_lane_change.png")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", help="the --out directory of kerb validate")
    directory = parser.parse_args().dir
    try:
        if not os.path.isdir(directory):
            raise InputError(f"{directory}: not a directory")
        # Both required tables are read before anything is drawn.
        steady = read_table(os.path.join(directory, "steady.csv"),
                            ["speed_kmh", "target_g", "model", "steer_rad", "lateral_accel_g",
                             "yaw_rate_gain_1ps", "gain_error"])
        frequency = read_table(os.path.join(directory, "frequency.csv"),
                               ["speed_kmh", "frequency_hz", "model", "yaw_rate_gain_1ps",
                                "yaw_rate_phase_deg"])
        plot_steady(directory, steady)
        plot_frequency(directory, frequency)
        plot_step_steer(directory)
        plot_double_lane_change(directory)
    except (InputError, OSError, UnicodeDecodeError, csv.Error) as e:
        print(f"plot_validation: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
