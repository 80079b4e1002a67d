#!/usr/bin/env python3
"""Generates assets/roads/test_field.csv: kerb's closed test-field loop as surveyed centre-line points.

The loop is a curvature profile kappa(s) integrated in arc length s (see README.md in this folder):
each half is a 100 m straight, an S-bend of clothoids and R = 100 m arcs, an 80 m straight and a
180-degree left turn (clothoid, R = 70 m arc, clothoid). The second half repeats the first half's
curvature sequence, so it is the first half rotated by 180 degrees about the midpoint of the first
half's end points, and the loop closes exactly. Starts at (0, 0) heading east, counter-clockwise.

Standard library only and deterministic: `python3 make_test_field.py [output.csv]`.
"""

import math
import sys

LANE_WIDTH_M = 3.0
SURVEY_SPACING_M = 2.0  # arc length between written survey points, m
STEP_M = 0.01  # integration step, m
SPEED_MPS = 50.0 / 3.6  # the lane-keeping task's constant speed, for the printed lateral accelerations

R_S_BEND_M = 100.0
R_TURN_M = 70.0
CLOTHOID_S_BEND_M = 30.0
ARC_S_BEND_M = 20.0
CLOTHOID_TURN_M = 50.0
# The turn's arc closes the heading change to exactly pi: each clothoid turns L / (2 R).
ARC_TURN_M = R_TURN_M * (math.pi - CLOTHOID_TURN_M / R_TURN_M)  # = 70 pi - 50 m

# One half of the loop: (length m, curvature at start 1/m, curvature at end 1/m); curvature is
# linear in arc length within a piece (a clothoid when the two differ).
K_S = 1.0 / R_S_BEND_M
K_T = 1.0 / R_TURN_M
HALF = [
    (100.0, 0.0, 0.0),  # straight
    (CLOTHOID_S_BEND_M, 0.0, K_S),  # S-bend, left part
    (ARC_S_BEND_M, K_S, K_S),
    (CLOTHOID_S_BEND_M, K_S, 0.0),
    (CLOTHOID_S_BEND_M, 0.0, -K_S),  # S-bend, right part
    (ARC_S_BEND_M, -K_S, -K_S),
    (CLOTHOID_S_BEND_M, -K_S, 0.0),
    (80.0, 0.0, 0.0),  # straight
    (CLOTHOID_TURN_M, 0.0, K_T),  # 180-degree left turn
    (ARC_TURN_M, K_T, K_T),
    (CLOTHOID_TURN_M, K_T, 0.0),
]
PIECES = HALF + HALF

# 5-point Gauss-Legendre nodes and weights on [-1, 1].
GL_NODES = (0.0, -0.5384693101056831, 0.5384693101056831, -0.9061798459386640, 0.9061798459386640)
GL_WEIGHTS = (0.5688888888888889, 0.4786286704993665, 0.4786286704993665, 0.2369268850561891,
              0.2369268850561891)


def heading_in_piece(theta0, k0, k1, length, sigma):
    """Exact heading sigma metres into a piece whose curvature goes linearly from k0 to k1."""
    return theta0 + k0 * sigma + (k1 - k0) * sigma * sigma / (2.0 * length)


def integrate_piece(x, y, theta0, piece, s0, samples, next_sample):
    """Integrates position over one piece starting at arc length s0 (heading analytic, position by
    5-point Gauss-Legendre on STEP_M sub-steps, exact to rounding here); appends the survey points
    next_sample * SURVEY_SPACING_M, ... that fall inside it. Returns (x, y, heading at the end,
    index of the next survey point)."""
    length, k0, k1 = piece
    # Break the piece at the survey arc lengths that fall inside it, then into STEP_M steps.
    # A survey point exactly at the piece's start (a piece boundary) is written before integrating.
    cuts = [0.0]
    while next_sample * SURVEY_SPACING_M < s0 + length - 1e-9:
        s_survey = next_sample * SURVEY_SPACING_M
        if s_survey <= s0 + 1e-9:
            samples.append((x, y))
        else:
            cuts.append(s_survey - s0)
        next_sample += 1
    cuts.append(length)
    for a, b in zip(cuts[:-1], cuts[1:]):
        steps = max(1, math.ceil((b - a) / STEP_M - 1e-9))
        h = (b - a) / steps
        for i in range(steps):
            lo = a + i * h
            mid = lo + 0.5 * h
            dx = dy = 0.0
            for node, weight in zip(GL_NODES, GL_WEIGHTS):
                th = heading_in_piece(theta0, k0, k1, length, mid + 0.5 * h * node)
                dx += weight * math.cos(th)
                dy += weight * math.sin(th)
            x += 0.5 * h * dx
            y += 0.5 * h * dy
        if b < length:  # a survey point sits at the end of this sub-interval
            samples.append((x, y))
    return x, y, heading_in_piece(theta0, k0, k1, length, length), next_sample


def build():
    """Returns (survey points, total length m, closure position error m, closure heading error rad)."""
    x = y = theta = s = 0.0
    samples = [(0.0, 0.0)]
    next_sample = 1  # index of the next survey point; point i sits at arc length i * SURVEY_SPACING_M
    for piece in PIECES:
        x, y, theta, next_sample = integrate_piece(x, y, theta, piece, s, samples, next_sample)
        s += piece[0]
    closure_pos = math.hypot(x, y)
    closure_heading = abs(theta - 2.0 * math.pi)
    return samples, s, closure_pos, closure_heading


def fmt(v):
    """6 decimals (micrometres), never "-0.000000"."""
    v = round(v, 6)
    return f"{0.0 if v == 0.0 else v:.6f}"


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else __file__.rsplit("/", 1)[0] + "/test_field.csv"
    samples, length, closure_pos, closure_heading = build()
    if closure_pos > 1e-6 or closure_heading > 1e-6:
        sys.exit(f"the loop does not close: end is {closure_pos:.3e} m and {closure_heading:.3e} rad from the start")
    with open(out, "w", encoding="ascii", newline="\n") as f:
        f.write("x_m,y_m\n")
        for px, py in samples:
            f.write(f"{fmt(px)},{fmt(py)}\n")
    k_max = max(max(abs(k0), abs(k1)) for _, k0, k1 in PIECES)
    print(f"wrote {len(samples)} survey points to {out}")
    print(f"total length {length:.6f} m (780 + 140 pi), lane width {LANE_WIDTH_M} m")
    print(f"max curvature {k_max:.6f} 1/m (R = {1.0 / k_max:.1f} m): "
          f"{SPEED_MPS ** 2 * k_max:.2f} m/s^2 lateral at 50 km/h")
    print(f"closure error {closure_pos:.2e} m, {closure_heading:.2e} rad")


if __name__ == "__main__":
    main()
