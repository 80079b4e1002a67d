// kerb validate: the bicycle model's fidelity study against the Bullet car, and the transfer of a
// trained policy to the physics world (studies/include/kerb/studies/validation.hpp does the
// driving).
#include <fmt/format.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <stdexcept>

#include "commands.hpp"
#include "keys.hpp"
#include "kerb/agents/checkpoint.hpp"
#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "kerb/studies/lane_keeping_evaluation.hpp"
#include "kerb/studies/validation.hpp"

namespace kerb::cli {
namespace {

namespace fs = std::filesystem;
using studies::ValidationModel;

std::string num(double v) {
  return format_number(v);
}

std::string fixed(double v, int digits) {
  return std::isfinite(v) ? fmt::format("{:.{}f}", v, digits) : std::string("–");
}

std::string share(double v) {  // a non-negative share, as a percentage
  return std::isfinite(v) ? fmt::format("{:.1f}%", 100.0 * v) : std::string("–");
}

std::string percent(double v) {
  return std::isfinite(v) ? fmt::format("{:+.1f}%", 100.0 * v) : std::string("–");
}

// timeseries/<manoeuvre>_<speed>kmh.csv: t_s, then per model its columns.
std::string timeseries_csv(const studies::ManoeuvreRun& run) {
  std::string out = "t_s";
  for (const auto& m : run.models) {
    const std::string n = studies::model_name(m.model);
    for (const char* c : {"steer_rad", "x_m", "y_m", "yaw_rad", "vy_mps", "r_rps", "ay_mps2", "path_error_m"})
      out += fmt::format(",{}_{}", n, c);
  }
  out += '\n';
  for (std::size_t k = 0; k < run.t_s.size(); ++k) {
    out += num(run.t_s[k]);
    for (const auto& m : run.models) {
      for (const auto* c :
           {&m.steer_rad, &m.x_m, &m.y_m, &m.yaw_rad, &m.vy_mps, &m.r_rps, &m.ay_mps2, &m.path_error_m}) {
        out += ',';
        out += num((*c)[k]);
      }
    }
    out += '\n';
  }
  return out;
}

std::string steady_csv(const studies::ValidationReport& r) {
  std::string out =
      "speed_kmh,target_g,model,radius_m,steer_rad,yaw_rate_rps,lateral_velocity_mps,lateral_accel_g,"
      "yaw_rate_gain_1ps,gain_error,path_error_m\n";
  for (const auto& p : r.steady) {
    out += fmt::format("{},{},{},{},{},{},{},{},{},{},{}\n", num(p.speed_kmh), num(p.target_g),
                       studies::model_name(p.model), num(p.radius_m), num(p.steer_rad), num(p.yaw_rate_rps),
                       num(p.lateral_velocity_mps), num(p.lateral_accel_g), num(p.yaw_rate_gain_1ps),
                       num(p.gain_error), num(p.path_error_m));
  }
  return out;
}

std::string frequency_csv(const studies::ValidationReport& r) {
  std::string out =
      "speed_kmh,frequency_hz,model,yaw_rate_gain_1ps,yaw_rate_phase_deg,lateral_accel_gain_mps2_per_rad,"
      "gain_error,phase_error_deg\n";
  for (const auto& p : r.frequency) {
    out += fmt::format("{},{},{},{},{},{},{},{}\n", num(p.speed_kmh), num(p.frequency_hz),
                       studies::model_name(p.model), num(p.yaw_rate_gain_1ps), num(p.yaw_rate_phase_deg),
                       num(p.lateral_accel_gain_mps2_per_rad), num(p.gain_error), num(p.phase_error_deg));
  }
  return out;
}

std::string metrics_csv(const studies::ValidationReport& r) {
  std::string out =
      "manoeuvre,speed_kmh,model,reference,yaw_rate_rmse_rps,yaw_rate_peak_error_rps,yaw_rate_nrmse,"
      "lateral_velocity_rmse_mps,position_rmse_m,path_rmse_m,model_path_rmse_m,peak_lateral_accel_g\n";
  for (const auto& m : r.metrics) {
    out += fmt::format("{},{},{},{},{},{},{},{},{},{},{},{}\n", m.manoeuvre, num(m.speed_kmh),
                       studies::model_name(m.model), studies::model_name(m.reference),
                       num(m.yaw_rate_rmse_rps), num(m.yaw_rate_peak_error_rps), num(m.yaw_rate_nrmse),
                       num(m.lateral_velocity_rmse_mps), num(m.position_rmse_m), num(m.path_rmse_m),
                       num(m.model_path_rmse_m), num(m.peak_lateral_accel_g));
  }
  return out;
}

std::string metrics_md_table(const studies::ValidationReport& r, bool (*keep)(const studies::RunMetrics&)) {
  std::string out =
      "| manoeuvre | km/h | model | against | yaw-rate RMSE (rad/s) | peak error (rad/s) | RMSE / peak | "
      "v_y RMSE (m/s) | position RMSE (m) | path RMSE, car / model (m) | peak a_y of the car (g) |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& m : r.metrics) {
    if (keep && !keep(m)) continue;
    out += fmt::format("| {} | {:g} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n", m.manoeuvre,
                       m.speed_kmh, studies::model_name(m.model), studies::model_name(m.reference),
                       fixed(m.yaw_rate_rmse_rps, 4), fixed(m.yaw_rate_peak_error_rps, 4),
                       share(m.yaw_rate_nrmse), fixed(m.lateral_velocity_rmse_mps, 4),
                       fixed(m.position_rmse_m, 3),
                       std::isfinite(m.path_rmse_m)
                           ? fmt::format("{} / {}", fixed(m.path_rmse_m, 3), fixed(m.model_path_rmse_m, 3))
                           : std::string("–"),
                       fixed(m.peak_lateral_accel_g, 2));
  }
  return out;
}

const studies::SteadyPoint* find_steady(const studies::ValidationReport& r, double kmh, double level,
                                        ValidationModel m) {
  for (const auto& p : r.steady)
    if (p.speed_kmh == kmh && p.target_g == level && p.model == m) return &p;
  return nullptr;
}

const studies::FrequencyPoint* find_frequency(const studies::ValidationReport& r, double kmh, double f,
                                              ValidationModel m) {
  for (const auto& p : r.frequency)
    if (p.speed_kmh == kmh && p.frequency_hz == f && p.model == m) return &p;
  return nullptr;
}

struct TransferRow {
  std::string controller, dynamics;
  studies::LaneKeepingEvaluation ev;
};

std::string transfer_csv(const std::vector<TransferRow>& rows) {
  std::string out =
      "controller,dynamics,episodes,mean_return,std_return,mean_abs_lateral_m,max_abs_lateral_m,departures,"
      "beyond_linear_tyres_fraction,max_abs_lateral_accel_mps2\n";
  for (const auto& t : rows) {
    out += fmt::format("{},{},{},{},{},{},{},{},{},{}\n", t.controller, t.dynamics, t.ev.episodes,
                       num(t.ev.mean_return), num(t.ev.std_return), num(t.ev.mean_abs_lateral_m),
                       num(t.ev.max_abs_lateral_m), t.ev.departures, num(t.ev.beyond_linear_tyres_fraction),
                       num(t.ev.max_abs_lateral_accel_mps2));
  }
  return out;
}

std::string summary_md(const studies::ValidationReport& r, const std::vector<TransferRow>& transfer,
                       const std::string& checkpoint, int episodes) {
  const auto& o = r.options;
  const auto& v = r.vehicle;
  const auto& b = r.bullet;
  std::string out = "# kerb validate: the bicycle model against the Bullet car\n\n";
  out += fmt::format(
      "Vehicle: m = {:g} kg, I_z = {:g} kg m^2, l_f = {:g} m, l_r = {:g} m, C_f = {:g} N/rad, C_r = {:g} "
      "N/rad "
      "(per axle), track {:g} m, CG height {:g} m, wheel radius {:g} m.\n",
      v.mass_kg, v.yaw_inertia_kgm2, v.cg_to_front_axle_m, v.cg_to_rear_axle_m,
      v.front_axle_cornering_stiffness_npr, v.rear_axle_cornering_stiffness_npr, v.track_width_m,
      v.cg_height_m, v.wheel_radius_m);
  out += fmt::format(
      "Bullet: {} Hz physics, friction coefficient {:g}, ride frequency {:g} Hz, damping ratio {:g}, roll "
      "centre {:g} m, roll / pitch inertia {:g} / {:g} kg m^2. Sample period {:.4f} s. Wall time {:.2f} "
      "s.\n\n",
      b.physics_hz, b.friction_coefficient, b.ride_frequency_hz, b.damping_ratio, b.roll_centre_height_m,
      b.roll_inertia_kgm2, b.pitch_inertia_kgm2, o.sample_period_s, r.seconds);
  out +=
      "Models: `bicycle` (linear tyres, the paper's), `bullet_slip` (Fiala tyres per wheel fed by the "
      "suspension loads: the reference), `bullet_stock` (Bullet's stock friction: no slip angle)";
  out += r.fits.empty() ? ".\n\n" : ", `bicycle_fitted` (stiffnesses fitted to bullet_slip).\n\n";

  out += fmt::format(
      "## Where the bicycle model holds\n\nSteady cornering on circles of radius V^2 / (level g) at constant "
      "speed, one path-following driver for every model. The bicycle model holds where its steady yaw-rate "
      "gain "
      "r / delta is within {:g}% of the car's, from the lowest level up.\n\n"
      "| km/h | model | against | holds up to (g) | first level beyond (g) | worst error in range |\n"
      "|---|---|---|---|---|---|\n",
      100.0 * o.tolerance);
  for (const auto& w : r.validity) {
    out += fmt::format("| {:g} | {} | {} | {} | {} | {} |\n", w.speed_kmh, studies::model_name(w.model),
                       studies::model_name(w.reference), fixed(w.valid_up_to_g, 2),
                       fixed(w.first_invalid_g, 2), share(w.worst_error_in_range));
  }

  out += "\n## Steady-state yaw-rate gain (constant radius)\n\n| km/h | level (g) | car a_y, slip (g) |";
  std::vector<ValidationModel> models{ValidationModel::kBicycle, ValidationModel::kBulletSlip,
                                      ValidationModel::kBulletStock};
  if (!r.fits.empty()) models.push_back(ValidationModel::kBicycleFitted);
  for (const auto m : models) out += fmt::format(" {} r/delta (1/s) |", studies::model_name(m));
  out += " bicycle vs slip | bicycle vs stock |\n|---|---|---|";
  for (std::size_t i = 0; i < models.size() + 2; ++i) out += "---|";
  out += '\n';
  for (const double kmh : o.speeds_kmh) {
    for (const double level : o.circle_levels_g) {
      const auto* bicycle = find_steady(r, kmh, level, ValidationModel::kBicycle);
      const auto* slip = find_steady(r, kmh, level, ValidationModel::kBulletSlip);
      const auto* stock = find_steady(r, kmh, level, ValidationModel::kBulletStock);
      if (!bicycle || !slip || !stock) continue;
      out += fmt::format("| {:g} | {:g} | {} |", kmh, level, fixed(slip->lateral_accel_g, 2));
      for (const auto m : models)
        out += fmt::format(" {} |", fixed(find_steady(r, kmh, level, m)->yaw_rate_gain_1ps, 3));
      out += fmt::format(" {} | {} |\n", percent(bicycle->yaw_rate_gain_1ps / slip->yaw_rate_gain_1ps - 1.0),
                         percent(bicycle->yaw_rate_gain_1ps / stock->yaw_rate_gain_1ps - 1.0));
    }
  }

  out += fmt::format(
      "\n## Frequency response (sine steer, amplitude for {:g} g steady)\n\nYaw-rate gain (1/s) and phase "
      "(deg) of the fundamental over the last two cycles.\n\n| km/h | Hz |",
      o.sine_level_g);
  for (const auto m : models) out += fmt::format(" {} |", studies::model_name(m));
  out += " bicycle gain vs slip | bicycle phase vs slip (deg) |\n|---|---|";
  for (std::size_t i = 0; i < models.size() + 2; ++i) out += "---|";
  out += '\n';
  for (const double kmh : o.speeds_kmh) {
    for (const double f : o.sine_frequencies_hz) {
      const auto* bicycle = find_frequency(r, kmh, f, ValidationModel::kBicycle);
      const auto* slip = find_frequency(r, kmh, f, ValidationModel::kBulletSlip);
      if (!bicycle || !slip) continue;
      out += fmt::format("| {:g} | {:g} |", kmh, f);
      for (const auto m : models) {
        const auto* p = find_frequency(r, kmh, f, m);
        out += fmt::format(" {} / {} |", fixed(p->yaw_rate_gain_1ps, 3), fixed(p->yaw_rate_phase_deg, 1));
      }
      out += fmt::format(" {} | {} |\n", percent(bicycle->yaw_rate_gain_1ps / slip->yaw_rate_gain_1ps - 1.0),
                         fixed(bicycle->yaw_rate_phase_deg - slip->yaw_rate_phase_deg, 1));
    }
  }

  out += "\n## Step steer and the ISO 3888-1 double lane change\n\n";
  out += metrics_md_table(r, [](const studies::RunMetrics& m) {
    return m.manoeuvre.rfind("step_steer", 0) == 0 || m.manoeuvre == "double_lane_change";
  });
  out += "\nEvery run's metrics (sine and constant radius too): metrics.md, metrics.csv.\n";

  if (!r.fits.empty()) {
    out += fmt::format(
        "\n## Cornering-stiffness fit (--fit)\n\nLeast squares on the bicycle model's two equations (in N) "
        "over every sample with |a_y| <= {:g} g, derivatives by central differences.\n\n"
        "| from | C_f (N/rad) | C_r (N/rad) | samples | residual RMS (N) |\n|---|---|---|---|---|\n"
        "| nominal (VehicleParams) | {:.0f} | {:.0f} | | |\n",
        o.fit_limit_g, v.front_axle_cornering_stiffness_npr, v.rear_axle_cornering_stiffness_npr);
    for (const auto& f : r.fits) {
      out += fmt::format("| {} | {:.0f} | {:.0f} | {} | {:.1f} |\n", studies::model_name(f.source),
                         f.front_axle_npr, f.rear_axle_npr, f.samples, f.residual_rms_n);
    }
    out +=
        "\nThe fitted model (`bicycle_fitted`, from bullet_slip) is judged against bullet_slip in the tables "
        "above and in metrics.md.\n";
  }

  if (!transfer.empty()) {
    out += fmt::format(
        "\n## Transfer: the policy in the physics world\n\nCheckpoint `{}` (mean action) and the baseline "
        "controller, {} episodes each, the same starts in every world.\n\n"
        "| controller | dynamics | return | mean abs(d) (m) | departures | steps beyond 0.4 g | max abs(a_y) "
        "(m/s^2) |\n"
        "|---|---|---|---|---|---|---|\n",
        checkpoint, episodes);
    for (const auto& t : transfer) {
      out += fmt::format("| {} | {} | {:.3f} | {:.4f} | {} | {:.2f}% | {:.2f} |\n", t.controller, t.dynamics,
                         t.ev.mean_return, t.ev.mean_abs_lateral_m, t.ev.departures,
                         100.0 * t.ev.beyond_linear_tyres_fraction, t.ev.max_abs_lateral_accel_mps2);
    }
  }
  return out;
}

}  // namespace

int run_validate(const ValidateOptions& o) {
  // With a checkpoint inside a run folder, the run's configuration (as kerb eval does).
  sim::Config config = load_config_for(o.preset, o.checkpoint);
  if (config.get_string("task", PresetHeader{}.task) != "lane_keeping")
    throw sim::ConfigError(
        fmt::format("config file '{}': key 'task': kerb validate needs lane_keeping", config.source()));
  sim::LaneKeepingSetup setup = sim::load_lane_keeping(config);
  // The Bullet settings are needed whatever the preset drives.
  if (setup.env.dynamics != sim::Dynamics::kBullet)
    setup.env.bullet = sim::load_bullet_options(config, setup.env.control_period_s);
  const sim::LaneKeepingBaseline baseline = sim::load_lane_keeping_baseline(config);
  read_training_keys(config);
  config.check_all_used();

  const fs::path out(o.out);
  if (fs::exists(out / "summary.md") && !o.force) {
    throw std::runtime_error(fmt::format(
        "--out '{}': holds a validation already (summary.md); choose another folder or pass --force", o.out));
  }
  std::unique_ptr<agents::Checkpoint> checkpoint;
  if (!o.checkpoint.empty())
    checkpoint = std::make_unique<agents::Checkpoint>(agents::load_checkpoint(o.checkpoint));
  if (checkpoint && (checkpoint->policy.observation_dim() != 2 || checkpoint->policy.action_dim() != 1)) {
    throw std::runtime_error(
        fmt::format("checkpoint '{}': not a lane-keeping policy ({} observations, {} actions)", o.checkpoint,
                    checkpoint->policy.observation_dim(), checkpoint->policy.action_dim()));
  }

  studies::ValidationOptions options;
  if (!o.speeds_kmh.empty()) options.speeds_kmh = o.speeds_kmh;
  options.tolerance = o.tolerance;
  options.fit = o.fit;
  fmt::print("kerb validate: bicycle vs Bullet (slip and stock tyres) at {} km/h{}\n",
             fmt::join(options.speeds_kmh, ", "), o.fit ? ", with the stiffness fit" : "");
  const studies::ValidationReport report = studies::run_validation(setup.vehicle, setup.env.bullet, options);

  std::vector<TransferRow> transfer;
  if (checkpoint) {
    const ObservationPolicy policy = mean_action_policy(*checkpoint);
    double observation[2], action[1];
    const sim::LaneKeepingPolicy steer = [&](double d, double e) {
      observation[0] = d;
      observation[1] = e;
      policy(observation, action);
      return action[0];
    };
    const sim::LaneKeepingPolicy classic = [&](double d, double e) { return baseline.steer_rad(d, e); };
    const std::pair<const char*, std::pair<sim::Dynamics, sim::TyreModel>> worlds[] = {
        {"bicycle", {sim::Dynamics::kBicycle, sim::TyreModel::kSlip}},
        {"bullet_slip", {sim::Dynamics::kBullet, sim::TyreModel::kSlip}},
        {"bullet_stock", {sim::Dynamics::kBullet, sim::TyreModel::kStock}}};
    for (const auto& [controller, policy_fn] :
         {std::pair<const char*, const sim::LaneKeepingPolicy*>{"policy", &steer}, {"baseline", &classic}}) {
      for (const auto& [name, world] : worlds) {
        sim::LaneKeepingSetup s = setup;
        s.env.dynamics = world.first;
        s.env.bullet.tyres = world.second;
        transfer.push_back(
            {controller, name, studies::evaluate_lane_keeping(s, *policy_fn, o.episodes, o.seed)});
      }
    }
  }

  fs::create_directories(out / "timeseries");
  for (const auto& run : report.runs) {
    write_file(out / "timeseries" / fmt::format("{}_{:g}kmh.csv", run.name, run.speed_kmh),
               timeseries_csv(run));
  }
  write_file(out / "steady.csv", steady_csv(report));
  write_file(out / "frequency.csv", frequency_csv(report));
  write_file(out / "metrics.csv", metrics_csv(report));
  write_file(out / "metrics.md", "# Every run's metrics\n\n" + metrics_md_table(report, nullptr));
  if (!transfer.empty()) write_file(out / "transfer.csv", transfer_csv(transfer));
  if (!report.fits.empty()) {
    std::string fit = "source,front_axle_npr,rear_axle_npr,samples,residual_rms_n\n";
    for (const auto& f : report.fits)
      fit += fmt::format("{},{},{},{},{}\n", studies::model_name(f.source), num(f.front_axle_npr),
                         num(f.rear_axle_npr), f.samples, num(f.residual_rms_n));
    write_file(out / "fit.csv", fit);
  }
  const std::string summary = summary_md(report, transfer, o.checkpoint, o.episodes);
  write_file(out / "summary.md", summary);

  for (const auto& w : report.validity) {
    fmt::print(
        "  {} vs {} at {:g} km/h: steady yaw-rate gain within {:g}% up to {} g{}\n",
        studies::model_name(w.model), studies::model_name(w.reference), w.speed_kmh,
        100.0 * options.tolerance, fixed(w.valid_up_to_g, 2),
        std::isfinite(w.first_invalid_g) ? fmt::format(" (beyond at {:.2f} g)", w.first_invalid_g) : "");
  }
  for (const auto& f : report.fits)
    fmt::print("  fit from {}: C_f {:.0f} N/rad, C_r {:.0f} N/rad ({} samples)\n",
               studies::model_name(f.source), f.front_axle_npr, f.rear_axle_npr, f.samples);
  for (const auto& t : transfer)
    fmt::print("  {} on {}: return {:.3f}, mean |d| {:.4f} m, {} departures, {:.2f}% of steps beyond 0.4 g\n",
               t.controller, t.dynamics, t.ev.mean_return, t.ev.mean_abs_lateral_m, t.ev.departures,
               100.0 * t.ev.beyond_linear_tyres_fraction);
  fmt::print("  wrote {} ({} runs in {:.2f} s): summary.md, metrics.md, *.csv, timeseries/\n", o.out,
             report.runs.size(), report.seconds);

  if (o.plots) {
    const std::string script = scripts_dir() + "/plot_validation.py";
    const std::string command = shell_quote(python()) + " " + shell_quote(script) + " " + shell_quote(o.out);
    const int status = std::system(command.c_str());
    if (status != 0) {
      fmt::print(stderr,
                 "kerb validate: the plots were not drawn ('{}' failed); the tables are written. Install "
                 "python3-matplotlib (./install-deps.sh), set KERB_PYTHON, or pass --no-plots.\n",
                 command);
      return 1;
    }
  }
  return 0;
}

}  // namespace kerb::cli
