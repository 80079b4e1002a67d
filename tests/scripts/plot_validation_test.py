#!/usr/bin/env python3
"""scripts/plot_validation.py: a steady-state circle the car did not hold is told apart from the
curve (held()), and the steady-state figures are drawn with such points (they are crosses off the
curve, not points of it). Run: /usr/bin/python3 tests/scripts/plot_validation_test.py"""
import os
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "scripts"))
import plot_validation  # noqa: E402


def row(speed, target, model, ay, gain=6.6, error=0.0, steer=0.03):
    return {"speed_kmh": speed, "target_g": target, "model": model, "lateral_accel_g": ay,
            "yaw_rate_gain_1ps": gain, "gain_error": error, "steer_rad": steer}


class Held(unittest.TestCase):
    def test_within_ten_percent_of_the_circle_is_held(self):
        self.assertTrue(plot_validation.held(row(90, 0.5, "bullet_slip", 0.533)))
        self.assertTrue(plot_validation.held(row(90, 0.5, "bullet_slip", 0.45)))
        self.assertFalse(plot_validation.held(row(90, 0.6, "bullet_slip", 0.417)))  # slid out
        self.assertFalse(plot_validation.held(row(90, 0.8, "bullet_slip", -0.038)))  # spun

    def test_the_curve_leaves_out_what_was_not_held_and_the_figures_are_drawn(self):
        rows = [row(90, g / 10, "bicycle", g / 10) for g in range(1, 9)]
        rows += [row(90, 0.1, "bullet_slip", 0.1, error=-0.01), row(90, 0.5, "bullet_slip", 0.53, error=-0.09),
                 row(90, 0.6, "bullet_slip", 0.42, error=-0.52), row(90, 0.7, "bullet_slip", 0.59, error=-0.32)]
        drawn = []
        original = plot_validation.plot_not_held

        def spy(ax, pts, column, scale, model):
            missed = original(ax, pts, column, scale, model)
            drawn.append((model, column, missed))
            return missed

        plot_validation.plot_not_held = spy
        try:
            with tempfile.TemporaryDirectory() as d:
                plot_validation.plot_steady(d, rows)
                self.assertTrue(os.path.getsize(os.path.join(d, "steady_state_gain.png")) > 1000)
                self.assertTrue(os.path.getsize(os.path.join(d, "understeer.png")) > 1000)
        finally:
            plot_validation.plot_not_held = original
        self.assertIn(("bullet_slip", "yaw_rate_gain_1ps", True), drawn)
        self.assertIn(("bicycle", "yaw_rate_gain_1ps", False), drawn)
        ax_rows = [r for r in rows if r["model"] == "bullet_slip" and plot_validation.held(r)]
        self.assertEqual([r["target_g"] for r in ax_rows], [0.1, 0.5])


if __name__ == "__main__":
    unittest.main()
