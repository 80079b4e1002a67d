#include "kerb/sim/bullet_vehicle.hpp"

#include <btBulletDynamicsCommon.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "kerb/sim/config.hpp"
#include "kerb/sim/road.hpp"

namespace kerb::sim {
namespace {

// The chassis frame is Bullet's default vehicle frame: x right, y forward, z up. The stock friction
// code reads a wheel's axle from column 0 of its basis, which is right only with right index 0.
constexpr int kRightAxis = 0, kUpAxis = 2, kForwardAxis = 1;
constexpr int kWheels = 4;

template <class T>
void require(bool ok, const char* field, T value, const char* reason) {
  if (!ok) throw ConfigError(fmt::format("{}: {} (got {})", field, reason, value));
}

btScalar to_bt(double x) {
  return static_cast<btScalar>(x);
}

// Fiala brush-model lateral force (Pacejka 2012, sec. 3.2) for slip z = tan(alpha), cornering
// stiffness c [N/rad] and available force f_max [N]; left-positive force, opposing the slip.
double fiala_lateral_force(double z, double c, double f_max) {
  if (!(f_max > 0.0)) return 0.0;
  const double z_slide = 3.0 * f_max / c;
  if (std::abs(z) >= z_slide) return z > 0.0 ? -f_max : f_max;
  return -c * z + c * c * std::abs(z) * z / (3.0 * f_max) - c * c * c * z * z * z / (27.0 * f_max * f_max);
}

// Slip-based contact forces in place of Bullet's stock friction step (btRaycastVehicle::updateFriction
// is virtual for this purpose). Owns the whole contact impulse in the ground plane, drive included.
class SlipTyreVehicle final : public btRaycastVehicle {
 public:
  struct Tyre {
    double cornering_stiffness_npr = 0.0;  // per wheel: half its axle's
    double friction_coefficient = 1.0;
    double min_slip_speed_mps = 1.0;
    double roll_influence = 1.0;  // lateral forces act at this share of the contact's height below the CG
  };
  struct Diagnostics {
    double slip_angle_rad = 0.0, lateral_force_n = 0.0, longitudinal_force_n = 0.0;
  };

  SlipTyreVehicle(const btVehicleTuning& tuning, btRigidBody* chassis, btVehicleRaycaster* raycaster,
                  bool slip_tyres)
      : btRaycastVehicle(tuning, chassis, raycaster), slip_tyres_(slip_tyres) {}

  std::array<Tyre, kWheels> tyres;
  std::array<Diagnostics, kWheels> diagnostics;

  void updateFriction(btScalar time_step) override {
    if (!slip_tyres_) {
      btRaycastVehicle::updateFriction(time_step);
      return;
    }
    btRigidBody* body = getRigidBody();
    const btVector3 up = body->getCenterOfMassTransform().getBasis().getColumn(kUpAxis);
    for (int i = 0; i < getNumWheels(); ++i) {
      btWheelInfo& w = m_wheelInfo[i];
      Diagnostics& d = diagnostics[static_cast<std::size_t>(i)];
      d = Diagnostics{};
      if (!w.m_raycastInfo.m_isInContact) continue;
      const Tyre& tyre = tyres[static_cast<std::size_t>(i)];
      // Wheel frame on the ground: the chassis heading turned by the steer angle about the chassis up
      // axis, projected into the contact plane; axle (right) = heading x n. (Built from the chassis
      // axes rather than the wheel's basis, whose axle column Bullet 3.24 stores with the opposite sign.)
      const btMatrix3x3& chassis_basis = body->getCenterOfMassTransform().getBasis();
      const btScalar cs = btCos(w.m_steering), sn = btSin(w.m_steering);
      const btVector3& n = w.m_raycastInfo.m_contactNormalWS;
      btVector3 heading =
          chassis_basis.getColumn(kForwardAxis) * cs - chassis_basis.getColumn(kRightAxis) * sn;
      heading -= n * heading.dot(n);
      heading.normalize();
      const btVector3 axle = heading.cross(n);
      const btVector3 rel = w.m_raycastInfo.m_contactPointWS - body->getCenterOfMassPosition();
      // The roll-centre point above the contact: lateral forces act there (Bullet's rollInfluence,
      // with its up-axis fix), and the tyre slips with its velocity. The ray-cast wheel is rigid to the
      // body, so the contact point itself would swing sideways with every roll of the body, a scrub
      // that a suspension rolling about its roll axis does not have.
      const btVector3 rel_side = rel - up * (up.dot(rel) * to_bt(1.0 - tyre.roll_influence));
      const btVector3 v = body->getVelocityInLocalPoint(rel_side);
      const double v_forward = heading.dot(v), v_left = -axle.dot(v);
      const double z = v_left / std::max(std::abs(v_forward), tyre.min_slip_speed_mps);

      const double mu_fz =
          tyre.friction_coefficient * std::max(0.0, static_cast<double>(w.m_wheelsSuspensionForce));
      const double fx = std::clamp(static_cast<double>(w.m_engineForce), -0.98 * mu_fz, 0.98 * mu_fz);
      const double fy =
          fiala_lateral_force(z, tyre.cornering_stiffness_npr, std::sqrt(mu_fz * mu_fz - fx * fx));
      d.slip_angle_rad = std::atan(z);
      d.lateral_force_n = fy;
      d.longitudinal_force_n = fx;

      if (fx != 0.0) body->applyImpulse(heading * to_bt(fx * time_step), rel);
      if (fy != 0.0) body->applyImpulse(axle * to_bt(-fy * time_step), rel_side);
    }
  }

 private:
  bool slip_tyres_;
};

}  // namespace

const KeyTable<BulletOptions>& bullet_keys() {
  using C = BulletOptions;
  constexpr double kBig = 1e9;
  static const KeyTable<C> keys =
      KeyTable<C>()
          .choice("env.bullet_tyres", &C::tyres,
                  std::vector<std::pair<std::string, TyreModel>>{{"slip", TyreModel::kSlip}, {"stock", TyreModel::kStock}},
                  "Bullet's contact model: slip-angle tyres, or its stock raycast friction")
          .integer("env.physics_hz", &C::physics_hz, 30, 10000, "Hz",
                   "fixed physics steps per second (the control period must be a whole number of them)")
          .real("vehicle.friction_coefficient", &C::friction_coefficient, 0.05, 3.0, "", "peak tyre-road friction mu")
          .real("vehicle.ride_frequency_hz", &C::ride_frequency_hz, 0.3, 10.0, "Hz",
                "undamped heave frequency of each corner on its spring")
          .real("vehicle.damping_ratio", &C::damping_ratio, 0.01, 2.0, "",
                "suspension damping as a share of each corner's critical damping")
          .real("vehicle.suspension_travel_m", &C::suspension_travel_m, 0.01, 1.0, "m",
                "travel either side of the static ride height")
          .real("vehicle.roll_centre_height_m", &C::roll_centre_height_m, 0.0, 10.0, "m",
                "height above ground where lateral tyre forces act on the body")
          .real("vehicle.roll_inertia_kgm2", &C::roll_inertia_kgm2, 1e-3, kBig, "kg m^2",
                "chassis moment of inertia about its longitudinal axis")
          .real("vehicle.pitch_inertia_kgm2", &C::pitch_inertia_kgm2, 1e-3, kBig, "kg m^2",
                "chassis moment of inertia about its lateral axis");
  return keys;
}

void validate(const BulletOptions& o) {
  bullet_keys().check<ConfigError>(o);
  // The speed controller's settings, not configuration keys.
  for (const auto& [name, value] : {std::pair<const char*, double>{"speed_gain_1ps", o.speed_gain_1ps},
                                    std::pair<const char*, double>{"min_slip_speed_mps", o.min_slip_speed_mps}})
    require(std::isfinite(value) && value > 0.0, name, value, "must be > 0");
  require(std::isfinite(o.speed_integral_gain_1ps2) && o.speed_integral_gain_1ps2 >= 0.0,
          "speed_integral_gain_1ps2", o.speed_integral_gain_1ps2, "must be >= 0");
}

int physics_steps_per_period(const BulletOptions& options, double control_period_s) {
  const double steps = control_period_s * options.physics_hz;
  const auto n = static_cast<int>(std::lround(steps));
  if (!(std::isfinite(control_period_s) && n >= 1 && std::abs(steps - n) < 1e-6)) {
    throw ConfigError(
        fmt::format("env.physics_hz: the control period {} s is not a whole number of physics steps at {} Hz",
                    control_period_s, options.physics_hz));
  }
  return n;
}

struct BulletVehicle::World {
  btDefaultCollisionConfiguration collision_config;
  btCollisionDispatcher dispatcher{&collision_config};
  btDbvtBroadphase broadphase;
  btSequentialImpulseConstraintSolver solver;
  btDiscreteDynamicsWorld world{&dispatcher, &broadphase, &solver, &collision_config};
  btStaticPlaneShape ground_shape{btVector3(0, 0, 1), 0};
  std::unique_ptr<btRigidBody> ground;
  std::unique_ptr<btBoxShape> chassis_shape;
  std::unique_ptr<btRigidBody> chassis;
  std::unique_ptr<btDefaultVehicleRaycaster> raycaster;
  std::unique_ptr<SlipTyreVehicle> vehicle;
  double speed_integral_m = 0.0;  // speed controller's integral of the error, m

  World() = default;
  World(const World&) = delete;
  World& operator=(const World&) = delete;
  ~World() {
    // Bullet does not own what was added: take everything out before the members go.
    if (vehicle) world.removeAction(vehicle.get());
    if (chassis) world.removeRigidBody(chassis.get());
    if (ground) world.removeRigidBody(ground.get());
  }
};

BulletVehicle::BulletVehicle(const VehicleParams& vehicle, const BulletOptions& options,
                             double control_period_s)
    : vehicle_(vehicle), options_(options) {
  validate(vehicle_);
  validate(options_);
  substeps_ = physics_steps_per_period(options_, control_period_s);
  physics_step_s_ = 1.0 / options_.physics_hz;

  const double m = vehicle_.mass_kg, g = kGravity_mps2, lf = vehicle_.cg_to_front_axle_m,
               lr = vehicle_.cg_to_rear_axle_m, wheelbase = vehicle_.wheelbase_m();
  const double omega = 2.0 * std::numbers::pi * options_.ride_frequency_hz;
  const double static_deflection_m = g / (omega * omega);  // the same at every corner
  // Suspension lengths (hard point to wheel centre): at rest the spring is compressed by the static
  // deflection, with `travel` left before the bump stop.
  const double static_length_m = options_.suspension_travel_m + 0.02;
  const double rest_length_m = static_length_m + static_deflection_m;
  const double hard_point_z = -(vehicle_.cg_height_m - vehicle_.wheel_radius_m - static_length_m);
  if (hard_point_z > 0.5 * vehicle_.cg_height_m) {
    throw ConfigError(
        fmt::format("vehicle.cg_height_m: {} m leaves no room for a {} m wheel and {} m of travel",
                    vehicle_.cg_height_m, vehicle_.wheel_radius_m, options_.suspension_travel_m));
  }
  if (options_.roll_centre_height_m >= vehicle_.cg_height_m) {
    throw ConfigError(fmt::format("vehicle.roll_centre_height_m: {} m must be below the CG height {} m",
                                  options_.roll_centre_height_m, vehicle_.cg_height_m));
  }

  world_ = std::make_unique<World>();
  World& w = *world_;
  w.world.setGravity(btVector3(0, 0, to_bt(-g)));
  {
    btRigidBody::btRigidBodyConstructionInfo info(0, nullptr, &w.ground_shape);
    w.ground = std::make_unique<btRigidBody>(info);
    w.world.addRigidBody(w.ground.get());
  }
  // The box only gives the body a shape; mass and inertia are set explicitly. It collides with
  // nothing (mask 0), so the wheel rays see only the ground.
  w.chassis_shape = std::make_unique<btBoxShape>(
      btVector3(to_bt(0.5 * vehicle_.body_width_m), to_bt(0.5 * vehicle_.body_length_m), to_bt(0.35)));
  {
    const btVector3 inertia(to_bt(options_.pitch_inertia_kgm2), to_bt(options_.roll_inertia_kgm2),
                            to_bt(vehicle_.yaw_inertia_kgm2));
    btRigidBody::btRigidBodyConstructionInfo info(to_bt(m), nullptr, w.chassis_shape.get(), inertia);
    w.chassis = std::make_unique<btRigidBody>(info);
    w.chassis->setMassProps(to_bt(m), inertia);
    w.chassis->setDamping(0, 0);
    w.chassis->setActivationState(DISABLE_DEACTIVATION);
    w.world.addRigidBody(w.chassis.get(), btBroadphaseProxy::DefaultFilter, 0);
  }
  w.raycaster = std::make_unique<btDefaultVehicleRaycaster>(&w.world);
  btRaycastVehicle::btVehicleTuning tuning;
  w.vehicle = std::make_unique<SlipTyreVehicle>(tuning, w.chassis.get(), w.raycaster.get(),
                                                options_.tyres == TyreModel::kSlip);
  w.vehicle->setCoordinateSystem(kRightAxis, kUpAxis, kForwardAxis);
  w.world.addAction(w.vehicle.get());

  const double half_track = 0.5 * vehicle_.track_width_m;
  const double roll_influence = (vehicle_.cg_height_m - options_.roll_centre_height_m) / vehicle_.cg_height_m;
  for (int i = 0; i < kWheels; ++i) {
    const bool front = i < 2, left = i % 2 == 0;
    const double axle_share = front ? lr / wheelbase : lf / wheelbase;  // static weight on this axle
    const double corner_mass_kg = 0.5 * m * axle_share;
    const btVector3 hard_point(to_bt(left ? -half_track : half_track), to_bt(front ? lf : -lr),
                               to_bt(hard_point_z));
    btWheelInfo& wi =
        w.vehicle->addWheel(hard_point, btVector3(0, 0, -1), btVector3(1, 0, 0), to_bt(rest_length_m),
                            to_bt(vehicle_.wheel_radius_m), tuning, front);
    // Bullet's spring and damper forces are per unit chassis mass.
    wi.m_suspensionStiffness = to_bt(omega * omega * corner_mass_kg / m);
    const double damping = 2.0 * options_.damping_ratio * omega * corner_mass_kg / m;
    wi.m_wheelsDampingCompression = to_bt(damping);
    wi.m_wheelsDampingRelaxation = to_bt(damping);
    wi.m_maxSuspensionTravelCm = to_bt(100.0 * (static_deflection_m + options_.suspension_travel_m));
    wi.m_maxSuspensionForce = to_bt(50.0 * m * g);
    wi.m_frictionSlip = to_bt(options_.friction_coefficient);
    wi.m_rollInfluence = to_bt(roll_influence);
    SlipTyreVehicle::Tyre& tyre = w.vehicle->tyres[static_cast<std::size_t>(i)];
    tyre.cornering_stiffness_npr = 0.5 * (front ? vehicle_.front_axle_cornering_stiffness_npr
                                                : vehicle_.rear_axle_cornering_stiffness_npr);
    tyre.friction_coefficient = options_.friction_coefficient;
    tyre.min_slip_speed_mps = options_.min_slip_speed_mps;
    tyre.roll_influence = roll_influence;
  }
  reset(BicycleState{}, 10.0);
}

BulletVehicle::~BulletVehicle() = default;

void BulletVehicle::reset(const BicycleState& s, double speed_mps) {
  if (!(std::isfinite(speed_mps) && speed_mps >= 0.0) || !std::isfinite(s.x_m) || !std::isfinite(s.y_m) ||
      !std::isfinite(s.yaw_rad) || !std::isfinite(s.lateral_velocity_mps) || !std::isfinite(s.yaw_rate_rps)) {
    throw ConfigError(fmt::format("bullet vehicle: non-finite or negative start (speed {} m/s)", speed_mps));
  }
  World& w = *world_;
  set_speed_mps_ = speed_mps;
  last_lateral_accel_mps2_ = 0.0;
  origin_x_m_ = s.x_m;
  origin_y_m_ = s.y_m;
  w.speed_integral_m = 0.0;
  // Body frame y (forward) along the heading: a rotation by yaw - pi/2 about z.
  btTransform t;
  t.setIdentity();
  t.setRotation(btQuaternion(btVector3(0, 0, 1), to_bt(s.yaw_rad - 0.5 * std::numbers::pi)));
  t.setOrigin(btVector3(0, 0, to_bt(vehicle_.cg_height_m)));
  w.chassis->setCenterOfMassTransform(t);
  w.chassis->setInterpolationWorldTransform(t);
  const double c = std::cos(s.yaw_rad), sn = std::sin(s.yaw_rad);
  const btVector3 velocity(to_bt(speed_mps * c - s.lateral_velocity_mps * sn),
                           to_bt(speed_mps * sn + s.lateral_velocity_mps * c), 0);
  w.chassis->setLinearVelocity(velocity);
  w.chassis->setAngularVelocity(btVector3(0, 0, to_bt(s.yaw_rate_rps)));
  w.chassis->setInterpolationLinearVelocity(velocity);
  w.chassis->setInterpolationAngularVelocity(btVector3(0, 0, to_bt(s.yaw_rate_rps)));
  w.chassis->clearForces();
  w.vehicle->resetSuspension();
  for (int i = 0; i < kWheels; ++i) {
    btWheelInfo& wi = w.vehicle->getWheelInfo(i);
    wi.m_rotation = 0;
    wi.m_deltaRotation = 0;
    wi.m_steering = 0;
    wi.m_engineForce = 0;
    wi.m_brake = 0;
    wi.m_wheelsSuspensionForce = 0;
    w.vehicle->updateWheelTransform(i, false);
    w.vehicle->diagnostics[static_cast<std::size_t>(i)] = {};
  }
}

double BulletVehicle::step(double steer_rad) {
  World& w = *world_;
  btRigidBody& body = *w.chassis;
  const double dt = physics_step_s_, m = vehicle_.mass_kg;
  const double drive_limit_n = 0.5 * options_.friction_coefficient * m * kGravity_mps2;
  double peak = 0.0;
  w.vehicle->setSteeringValue(to_bt(steer_rad), 0);
  w.vehicle->setSteeringValue(to_bt(steer_rad), 1);
  for (int k = 0; k < substeps_; ++k) {
    // PI speed control through the rear wheels' drive force.
    const double error = set_speed_mps_ - forward_speed_mps();
    w.speed_integral_m += error * dt;
    const double drive_n = std::clamp(
        m * (options_.speed_gain_1ps * error + options_.speed_integral_gain_1ps2 * w.speed_integral_m),
        -drive_limit_n, drive_limit_n);
    w.vehicle->applyEngineForce(to_bt(0.5 * drive_n), 2);
    w.vehicle->applyEngineForce(to_bt(0.5 * drive_n), 3);
    const btVector3 v0 = body.getLinearVelocity();
    w.world.stepSimulation(to_bt(dt), 0, to_bt(dt));  // exactly one fixed step
    const btVector3 v1 = body.getLinearVelocity();
    // Lateral acceleration along the body's horizontal left axis.
    const btVector3 forward = body.getCenterOfMassTransform().getBasis().getColumn(kForwardAxis);
    const double fx = forward.x(), fy = forward.y(), norm = std::hypot(fx, fy);
    const double a_y = ((-fy / norm) * (v1.x() - v0.x()) + (fx / norm) * (v1.y() - v0.y())) / dt;
    if (std::abs(a_y) > std::abs(peak)) peak = a_y;
    last_lateral_accel_mps2_ = a_y;
  }
  return peak;
}

BicycleState BulletVehicle::planar_state() const {
  const btRigidBody& body = *world_->chassis;
  const btVector3 p = body.getCenterOfMassPosition();
  const btVector3 f = body.getCenterOfMassTransform().getBasis().getColumn(kForwardAxis);
  const btVector3 v = body.getLinearVelocity();
  BicycleState s;
  s.x_m = origin_x_m_ + p.x();
  s.y_m = origin_y_m_ + p.y();
  s.yaw_rad = std::atan2(static_cast<double>(f.y()), static_cast<double>(f.x()));
  const double norm = std::hypot(static_cast<double>(f.x()), static_cast<double>(f.y()));
  s.lateral_velocity_mps = (-f.y() * v.x() + f.x() * v.y()) / norm;
  s.yaw_rate_rps = body.getAngularVelocity().z();
  return s;
}

double BulletVehicle::forward_speed_mps() const {
  const btRigidBody& body = *world_->chassis;
  const btVector3 f = body.getCenterOfMassTransform().getBasis().getColumn(kForwardAxis);
  const btVector3 v = body.getLinearVelocity();
  const double norm = std::hypot(static_cast<double>(f.x()), static_cast<double>(f.y()));
  return (f.x() * v.x() + f.y() * v.y()) / norm;
}

double BulletVehicle::roll_rad() const {
  // The body's right axis rises when the body leans left: roll = asin(right . z).
  const btVector3 right = world_->chassis->getCenterOfMassTransform().getBasis().getColumn(kRightAxis);
  return -std::asin(std::clamp(static_cast<double>(right.z()), -1.0, 1.0));
}

double BulletVehicle::cg_height_m() const {
  return world_->chassis->getCenterOfMassPosition().z();
}

ChassisPose BulletVehicle::chassis_pose() const {
  const btTransform& t = world_->chassis->getCenterOfMassTransform();
  const btMatrix3x3& b = t.getBasis();
  ChassisPose pose;
  pose.position_m = {origin_x_m_ + t.getOrigin().x(), origin_y_m_ + t.getOrigin().y(), t.getOrigin().z()};
  // Car frame (x forward, y left, z up) = Bullet body axes (y, -x, z).
  for (int r = 0; r < 3; ++r) {
    pose.rotation[static_cast<std::size_t>(3 * r + 0)] = b[r][kForwardAxis];
    pose.rotation[static_cast<std::size_t>(3 * r + 1)] = -b[r][kRightAxis];
    pose.rotation[static_cast<std::size_t>(3 * r + 2)] = b[r][kUpAxis];
  }
  return pose;
}

WheelState BulletVehicle::wheel(int i) const {
  if (i < 0 || i >= kWheels) throw std::out_of_range(fmt::format("bullet vehicle: no wheel {}", i));
  const btWheelInfo& wi = world_->vehicle->getWheelInfo(i);
  const auto& d = world_->vehicle->diagnostics[static_cast<std::size_t>(i)];
  WheelState s;
  const btVector3& c = wi.m_worldTransform.getOrigin();
  s.centre_m = {origin_x_m_ + c.x(), origin_y_m_ + c.y(), c.z()};
  s.steer_rad = wi.m_steering;
  s.spin_rad = wi.m_rotation;
  s.normal_load_n = wi.m_wheelsSuspensionForce;
  s.in_contact = wi.m_raycastInfo.m_isInContact;
  s.slip_angle_rad = d.slip_angle_rad;
  s.lateral_force_n = d.lateral_force_n;
  s.longitudinal_force_n = d.longitudinal_force_n;
  return s;
}

}  // namespace kerb::sim
