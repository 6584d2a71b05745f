#pragma once
/// @file fiber_plant.hpp
/// The fibre on the tube as the plant of a simulated rig (one lateral axis, x): the rod + tube
/// interconnection of closed_loop.hpp without the controller, advanced between the rig's ticks
/// with the tube voltage and the push held, by the implicit midpoint rule (A-stable and
/// energy-consistent; one Newton solve per step).

#include <memory>

#include "phrod/loop/closed_loop.hpp"
#include "phrod/rig/simulated_rig.hpp"

namespace phrod {

class FiberRigPlant final : public RigPlant {
 public:
  /// `elements`: rod elements; `max_step`: largest midpoint step, s (the rig's sample period is
  /// a good choice). Throws std::invalid_argument for invalid parameters.
  FiberRigPlant(const RodParams& rod, const PiezoParams& piezo, int elements = 20,
                double max_step = 1e-4);
  ~FiberRigPlant() override;

  void advance(double duration, double tube_voltage, double tip_force) override;
  double tip_position() const override { return tip_x_; }
  double actuator_position() const override;
  const Eigen::VectorXd& state() const { return state_; }
  double time() const { return time_; }

 private:
  class System;
  ClosedLoop model_;
  std::unique_ptr<System> system_;
  std::unique_ptr<Integrator> integrator_;
  Eigen::VectorXd state_;
  double time_ = 0.0;
  double tip_x_ = 0.0;
};

}  // namespace phrod
