// The fibre on the tube (include/phrod/rig/fiber_plant.hpp) as an FMI 2.0 Co-Simulation FMU:
// two lateral axes (x, y), each a FiberRigPlant, the port-Hamiltonian rod + tube
// interconnection advanced by the implicit midpoint rule. The axes are independent (the
// lateral axes decouple in the linear regime, docs/model.md): the y axis is a second plant
// driven along its own x, with the same parameters.
//
// Life cycle (FMI 2.0 §4.2.4): parameters are set after fmi2Instantiate; fmi2Exit
// InitializationMode builds both plants from them (RodParams, PiezoParams, elements, max_step:
// the core's checks, their sentence logged on failure), at rest at the zero-force equilibrium.
// fmi2DoStep(t, h) advances both axes by any h > 0 with the inputs set before it held (zero-
// order hold), cut into equal midpoint steps of at most max_step, and leaves the positions at
// t + h in the outputs. Links phrod_core, so SUNDIALS' shared libraries must be found at run
// time (the midpoint rule itself needs none of SUNDIALS' solvers).
//
// Every value set is checked against its row of variables.hpp (fmi2Error and a logged sentence
// naming the variable, its value and the valid range); the shared FMI functions are in
// fmu/common/fmi2_instance.cpp.
#include <cmath>
#include <exception>
#include <new>

#include "fmi2_instance.hpp"
#include "phrod/rig/fiber_plant.hpp"
#include "variables.hpp"

namespace {

using phrod::fmu::fail;
using phrod::fmu::InstanceBase;
using phrod::fmu::log_message;
using phrod::fmu::Mode;
namespace vr = phrod::fmu::plant;

constexpr int kAxes = 2;

struct Instance {
  InstanceBase base;  // first: the fmi2Component points at it (fmi2_instance.hpp)
  double reals[vr::kRealCount];
  fmi2Integer integers[vr::kIntegerCount];
  phrod::FiberRigPlant* axis[kAxes];  // made at the end of initialisation (new)
};

// The instance an fmi2Component (or its InstanceBase, the first member) points at.
Instance* as_instance(void* component) { return static_cast<Instance*>(component); }

// The rod and the tube the parameters describe.
void plant_params(const Instance* instance, phrod::RodParams* rod, phrod::PiezoParams* piezo) {
  const double* r = instance->reals;
  rod->length = r[vr::kLength];
  rod->radius = r[vr::kRadius];
  rod->youngs_modulus = r[vr::kYoungsModulus];
  rod->poisson_ratio = r[vr::kPoissonRatio];
  rod->density = r[vr::kDensity];
  rod->Bse = Eigen::Vector3d(r[vr::kBse], r[vr::kBse + 1], r[vr::kBse + 2]).asDiagonal();
  rod->Bbt = Eigen::Vector3d(r[vr::kBbt], r[vr::kBbt + 1], r[vr::kBbt + 2]).asDiagonal();
  piezo->mass = r[vr::kTubeMass];
  piezo->stiffness = r[vr::kTubeStiffness];
  piezo->damping = r[vr::kTubeDamping];
  piezo->force_factor = r[vr::kForceFactor];
}

void free_plants(Instance* instance) {
  for (phrod::FiberRigPlant*& plant : instance->axis) {
    delete plant;
    plant = nullptr;
  }
}

// The outputs from the plants (at rest before they exist).
void update_outputs(Instance* instance) {
  for (int a = 0; a < kAxes; ++a) {
    const phrod::FiberRigPlant* plant = instance->axis[a];
    instance->reals[vr::kTipX + a] = plant ? plant->tip_position() : 0.0;
    instance->reals[vr::kTubeX + a] = plant ? plant->actuator_position() : 0.0;
  }
}

}  // namespace

namespace phrod::fmu {

// Nothing is tunable: a value stored is all a set does.
fmi2Status on_reals_set(InstanceBase*, const fmi2ValueReference[], std::size_t, const char*) {
  return fmi2OK;
}

// Builds both plants from the parameters (the core's checks), at rest.
fmi2Status exit_initialization(InstanceBase* base, const char* function) {
  Instance* instance = as_instance(base);
  free_plants(instance);
  try {
    phrod::RodParams rod;
    phrod::PiezoParams piezo;
    plant_params(instance, &rod, &piezo);
    rod.validate();
    piezo.validate();
    for (phrod::FiberRigPlant*& plant : instance->axis) {
      plant = new phrod::FiberRigPlant(rod, piezo, instance->integers[vr::kElements],
                                       instance->reals[vr::kMaxStep]);
    }
  } catch (const std::exception& error) {
    free_plants(instance);
    return fail(base, "the parameters are not a valid plant: %s", function, error.what());
  }
  update_outputs(instance);
  log_message(base, fmi2OK, "logAll",
              "initialised: %d elements, midpoint step %.17g s, state size %d per axis",
              static_cast<int>(instance->integers[vr::kElements]), instance->reals[vr::kMaxStep],
              static_cast<int>(instance->axis[0]->state().size()));
  return fmi2OK;
}

// The plants are re-made at the next initialisation.
void on_reset(InstanceBase* base) {
  Instance* instance = as_instance(base);
  free_plants(instance);
  update_outputs(instance);
}

// Both axes advanced by h with the inputs held.
fmi2Status do_step(InstanceBase* base, double time, double step, const char* function) {
  Instance* instance = as_instance(base);
  if (!(std::isfinite(step) && step > 0.0)) {
    return fail(base,
                "communicationStepSize = %.17g s at t = %.17g s is refused: it must be finite "
                "and > 0",
                function, step, time);
  }
  const double* r = instance->reals;
  try {
    for (int a = 0; a < kAxes; ++a) {
      instance->axis[a]->advance(step, r[vr::kVoltageX + a], r[vr::kPushX + a]);
    }
  } catch (const std::exception& error) {
    // The step did not complete: the plants stay where they were left; only reset or free.
    base->mode = Mode::kTerminated;
    return fail(base, "the step from t = %.17g s failed: %s", function, time, error.what());
  }
  update_outputs(instance);
  return fmi2OK;
}

const Model& this_model() { return plant::kPlantModel; }

std::size_t instance_size() { return sizeof(Instance); }

// The plants are made at the end of initialisation; nothing to allocate before.
bool attach(InstanceBase* base, const fmi2CallbackFunctions*) {
  Instance* instance = as_instance(base);
  instance->base.reals = instance->reals;
  instance->base.integers = instance->integers;
  return true;
}

void detach(InstanceBase* base) { free_plants(as_instance(base)); }

}  // namespace phrod::fmu
