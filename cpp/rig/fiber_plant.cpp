#include "phrod/rig/fiber_plant.hpp"

#include <cmath>

#include "phrod/core/validation.hpp"

namespace phrod {

/// The plant with its inputs held: an OdeSystem for the integrator.
class FiberRigPlant::System final : public OdeSystem {
 public:
  explicit System(const ClosedLoop& model) : model_(model) {}
  int size() const override { return model_.state_size(); }
  void rhs(double, const Eigen::Ref<const Eigen::VectorXd>& x,
           Eigen::Ref<Eigen::VectorXd> xdot) override {
    model_.plant_rhs(x, force_, tip_force_, xdot);
  }
  const Eigen::SparseMatrix<double>& jacobian_pattern() const override {
    return model_.jacobian_pattern();
  }
  void jacobian(double, const Eigen::Ref<const Eigen::VectorXd>& x,
                Eigen::SparseMatrix<double>& jacobian) override {
    model_.plant_jacobian(x, tip_force_, jacobian);
  }
  Eigen::Vector2d force_ = Eigen::Vector2d::Zero();
  Eigen::Vector3d tip_force_ = Eigen::Vector3d::Zero();

 private:
  const ClosedLoop& model_;
};

namespace {
ClosedLoopOptions plant_options(const PiezoParams& piezo, int elements) {
  ClosedLoopOptions options;
  options.elements = elements;
  options.piezo = piezo;
  return options;  // the gains are not used by the plant
}
}  // namespace

FiberRigPlant::FiberRigPlant(const RodParams& rod, const PiezoParams& piezo, int elements,
                             double max_step)
    : model_(rod, plant_options(piezo, elements)) {
  require_positive("max_step", max_step, "s");
  system_ = std::make_unique<System>(model_);
  IntegratorOptions options;
  options.method = IntegratorMethod::kImplicitMidpoint;
  options.midpoint_step = max_step;
  options.rtol = 1e-6;
  // Newton's weights scaled to a 10 µm deflection of the tube.
  options.atol = model_.scaled_atol(options.rtol, 10e-6, piezo.stiffness);
  integrator_ = std::make_unique<Integrator>(*system_, options);
  state_ = model_.equilibrium(Eigen::Vector2d::Zero());
}

FiberRigPlant::~FiberRigPlant() = default;

void FiberRigPlant::advance(double duration, double tube_voltage, double tip_force) {
  if (duration <= 0.0) return;
  system_->force_ = Eigen::Vector2d(tube_voltage / model_.options().piezo.force_factor, 0.0);
  system_->tip_force_ = Eigen::Vector3d(tip_force, 0.0, 0.0);
  state_ = integrator_->integrate(time_, state_, {time_ + duration});
  time_ += duration;
  tip_x_ = model_.tip_position(state_).x();
}

double FiberRigPlant::actuator_position() const { return state_[model_.rod_state_size()]; }

}  // namespace phrod
