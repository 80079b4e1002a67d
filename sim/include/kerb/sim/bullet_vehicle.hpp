// A Bullet physics-engine car: a sprung chassis on four ray-cast wheels (btRaycastVehicle) driving
// on a ground plane, with either Bullet's stock wheel friction or a slip-based (Fiala) tyre at each
// wheel. It validates the 2-DOF bicycle model against higher-fidelity dynamics (suspension, roll,
// load transfer, saturating tyres) and can stand in for it in the lane-keeping task.
#pragma once

#include <array>
#include <memory>

#include "kerb/sim/bicycle.hpp"
#include "kerb/sim/vehicle.hpp"

namespace kerb::sim {

/// How the wheels make their contact forces.
enum class TyreModel {
  kStock,  ///< Bullet's own friction: a side impulse that stops the contact's sideways sliding (no slip
           ///< angle below saturation, so the car tracks like a kinematic bicycle), clipped at mu F_z
  kSlip,   ///< the Fiala brush tyre: lateral force from each wheel's slip angle and suspension load
};

/// Settings of the Bullet world that the bicycle model has no counterpart for. Defaults: a mid-size
/// sedan on dry asphalt (typical values; sources in docs/fidelity.md).
struct BulletOptions {
  TyreModel tyres = TyreModel::kSlip;  ///< contact model (config: env.bullet_tyres = "slip" | "stock")
  int physics_hz = 240;  ///< fixed physics steps per second (the control period must be a multiple)
  double friction_coefficient = 1.0;   ///< peak tyre-road friction mu (dry asphalt), both tyre modes
  double ride_frequency_hz = 1.5;      ///< undamped heave frequency of each corner on its spring, Hz
  double damping_ratio = 0.3;          ///< suspension damping as a share of each corner's critical damping
  double suspension_travel_m = 0.12;   ///< travel either side of the static ride height, m
  double roll_centre_height_m = 0.10;  ///< height above ground where lateral tyre forces act on the body, m
  double roll_inertia_kgm2 = 600.0;    ///< chassis moment of inertia about its longitudinal axis, kg m^2
  double pitch_inertia_kgm2 = 2800.0;  ///< chassis moment of inertia about its lateral axis, kg m^2
  double speed_gain_1ps = 2.0;         ///< speed controller: drive force per kg per m/s of error, 1/s
  double speed_integral_gain_1ps2 = 1.0;  ///< speed controller: integral gain, 1/s^2
  double min_slip_speed_mps = 1.0;        ///< slip angles use max(|forward contact speed|, this), m/s
};

/// Throws ConfigError naming the first field that is out of range.
void validate(const BulletOptions& options);

/// The Bullet world's keys (env.bullet_tyres, env.physics_hz, vehicle.friction_coefficient, ...).
const KeyTable<BulletOptions>& bullet_keys();

/// Physics steps per control period of `control_period_s`; throws ConfigError (naming env.physics_hz)
/// when the period is not a whole number of them.
int physics_steps_per_period(const BulletOptions& options, double control_period_s);

/// One wheel's state after the last physics step, for tests, diagnostics and drawing.
struct WheelState {
  std::array<double, 3> centre_m{};  ///< wheel centre in the world frame (x east, y north, z up), m
  double steer_rad = 0.0;            ///< steer angle, rad (left positive)
  double spin_rad = 0.0;             ///< accumulated rolling angle, rad
  double normal_load_n = 0.0;        ///< suspension force at the contact, N
  double slip_angle_rad = 0.0;   ///< atan(lateral / forward contact velocity), rad (slip tyres; 0 for stock)
  double lateral_force_n = 0.0;  ///< tyre force along the wheel's left axis, N (slip tyres; 0 for stock)
  double longitudinal_force_n = 0.0;  ///< tyre force along the wheel's heading, N (slip tyres; 0 for stock)
  bool in_contact = false;            ///< the wheel's ray hits the ground
};

/// Pose of the chassis' centre of mass in the world frame, for drawing.
struct ChassisPose {
  std::array<double, 3> position_m{};  ///< x east, y north, z up, m
  std::array<double, 9> rotation{};    ///< row-major rotation from the car frame (x forward, y left, z up)
};

/// A Bullet car at (nominally) constant speed, steered by its front wheels.
///
/// The chassis mass and yaw inertia (set explicitly, not from the box shape), the axle positions
/// (l_f, l_r), the track, the CG height and the wheel radius are `VehicleParams`', like the bicycle
/// model's. Each corner's spring is sized for `ride_frequency_hz` under its static load (front and
/// rear differ: l_r / L of the weight rests on the front axle), so the car sits level at rest with
/// its CG at `cg_height_m`. Physics runs at a fixed 1/physics_hz step, a fixed number of steps per
/// control period. A PI controller on the rear wheels' drive force holds the set speed.
///
/// Slip tyres (kSlip) replace btRaycastVehicle::updateFriction: at each wheel in contact, the slip
/// angle alpha = atan(v_lat / |v_fwd|) of the contact point's velocity in the wheel frame, the
/// suspension force F_z and the drive force F_x give the Fiala brush-model lateral force
///   F_y = -C z + C^2 |z| z / (3 F_m) - C^3 z^3 / (27 F_m^2),  z = tan(alpha), |z| < 3 F_m / C,
///   F_y = -F_m sign(alpha) beyond,  with F_m = sqrt((mu F_z)^2 - F_x^2)
/// (H. Pacejka, "Tire and Vehicle Dynamics", 3rd ed. 2012, sec. 3.2; the friction ellipse for the
/// longitudinal share). C is half the axle's cornering stiffness, so at small slip the axle makes
/// exactly the bicycle model's force and the two models differ only where the physics adds to it
/// (load transfer, roll, saturation, large angles). Wheel spin is not modelled: the drive force is
/// what the controller asks for, capped at 0.98 mu F_z.
class BulletVehicle {
 public:
  /// Builds the world and the car for steps of `control_period_s` (a whole number of physics steps);
  /// throws ConfigError on invalid parameters.
  BulletVehicle(const VehicleParams& vehicle, const BulletOptions& options, double control_period_s);
  ~BulletVehicle();
  BulletVehicle(const BulletVehicle&) = delete;
  BulletVehicle& operator=(const BulletVehicle&) = delete;

  /// Puts the car at the planar state `state` (pose, lateral velocity, yaw rate), driving forward at
  /// `speed_mps` (also the new set speed), level at its static ride height, the speed controller reset.
  void reset(const BicycleState& state, double speed_mps);

  /// Holds the front wheels at `steer_rad` for one control period; returns the period's peak lateral
  /// acceleration of the centre of mass (largest |a_y| over the physics steps, with its sign), m/s^2.
  double step(double steer_rad);

  /// The planar state: CG position, yaw of the body's forward axis, lateral velocity and yaw rate.
  BicycleState planar_state() const;
  /// Lateral acceleration of the centre of mass over the last physics step, m/s^2.
  double lateral_accel_mps2() const { return last_lateral_accel_mps2_; }
  /// Forward speed of the centre of mass along the body's horizontal heading, m/s.
  double forward_speed_mps() const;
  /// Roll angle of the body, rad (positive: left side up, the body leaning right).
  double roll_rad() const;
  /// Height of the centre of mass above the ground, m.
  double cg_height_m() const;
  /// The chassis pose, for drawing.
  ChassisPose chassis_pose() const;
  /// Wheel `i` (0 front left, 1 front right, 2 rear left, 3 rear right).
  WheelState wheel(int i) const;

  /// Set speed, m/s.
  double set_speed_mps() const { return set_speed_mps_; }
  /// Physics steps per control period.
  int substeps() const { return substeps_; }
  /// The settings.
  const BulletOptions& options() const { return options_; }

 private:
  struct World;  // the Bullet objects (keeps Bullet's headers out of this one)

  VehicleParams vehicle_;
  BulletOptions options_;
  int substeps_ = 0;
  double physics_step_s_ = 0.0;
  double set_speed_mps_ = 0.0;
  double last_lateral_accel_mps2_ = 0.0;
  double origin_x_m_ = 0.0;  // the world's origin in road coordinates (Bullet is single precision:
  double origin_y_m_ = 0.0;  // positions stay small by re-centring at every reset)
  std::unique_ptr<World> world_;
};

}  // namespace kerb::sim
