// Python bindings of modal_observer.hpp and reduced_model.hpp: the reduced per-axis model of
// the fibre on the tube, its derivation from the full plant, and the observer's gains.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <stdexcept>
#include <string>

#include "bindings.hpp"
#include "phrod/control/modal_observer.hpp"
#include "phrod/core/validation.hpp"
#include "phrod/loop/reduced_model.hpp"

namespace py = pybind11;

namespace phrod::bindings {

void bind_modal_observer(py::module_& module) {
  py::class_<ReducedModel>(module, "ReducedModel",
                           "z' = A z + B F, y = C z; z = [p_pzt, q_pzt, delta, delta'] (SI).")
      .def(py::init([](const Eigen::Matrix4d& A, const Eigen::Vector4d& B) {
             ReducedModel model{A, B};
             if (!model.valid()) {
               throw std::invalid_argument(
                   "ReducedModel: A and B must be finite, A row 0 = e2', row 2 = e4', "
                   "B[0] = B[2] = 0 and B[1] > 0");
             }
             return model;
           }),
           py::arg("A"), py::arg("B"))
      .def_readonly("A", &ReducedModel::A)
      .def_readonly("B", &ReducedModel::B)
      .def_property_readonly_static("C",
                                    [](py::object) { return Eigen::MatrixXd(ReducedModel::C()); })
      .def_property_readonly("stiffness", &ReducedModel::stiffness)
      .def_property_readonly("first_mode_frequency_hz", &ReducedModel::first_mode_frequency_hz)
      .def_property_readonly("first_mode_damping_ratio", &ReducedModel::first_mode_damping_ratio)
      .def("dc_gain", &ReducedModel::dc_gain);

  py::class_<ReducedModelReport>(module, "ReducedModelReport")
      .def_readonly("model", &ReducedModelReport::model)
      .def_readonly("first_mode_frequency_hz", &ReducedModelReport::first_mode_frequency_hz)
      .def_readonly("tube_frequency_hz", &ReducedModelReport::tube_frequency_hz)
      .def_readonly("static_correction", &ReducedModelReport::static_correction)
      .def_readonly("imaginary_residue", &ReducedModelReport::imaginary_residue);

  py::class_<ObserverNoise> noise_class(module, "ObserverNoise",
                                        "Noise model of the observer (SI).");
  // check() names the field and its range; the values are appended here.
  const auto check_noise = [](const ObserverNoise& noise) {
    const char* problem = noise.check();
    if (problem[0] != '\0') {
      throw std::invalid_argument(std::string(problem) +
                                  "; got force_noise = " + format_value(noise.force_noise) +
                                  ", mode_noise = " + format_value(noise.mode_noise) +
                                  ", sensor_noise = " + format_value(noise.sensor_noise) +
                                  ", sample_period = " + format_value(noise.sample_period));
    }
  };
  const ObserverNoise defaults;
  noise_class.def(py::init([check_noise](double force_noise, double mode_noise, double sensor_noise,
                                         double sample_period) {
                    ObserverNoise noise{force_noise, mode_noise, sensor_noise, sample_period};
                    check_noise(noise);
                    return noise;
                  }),
                  py::kw_only(), py::arg("force_noise") = defaults.force_noise,
                  py::arg("mode_noise") = defaults.mode_noise,
                  py::arg("sensor_noise") = defaults.sensor_noise,
                  py::arg("sample_period") = defaults.sample_period);
  ValidatedFields<ObserverNoise>(noise_class, check_noise)
      .field("force_noise", &ObserverNoise::force_noise, "N/sqrt(Hz), >= 0.")
      .field("mode_noise", &ObserverNoise::mode_noise, "m/s^2/sqrt(Hz), >= 0.")
      .field("sensor_noise", &ObserverNoise::sensor_noise, "Per-sample std, m, > 0.")
      .field("sample_period", &ObserverNoise::sample_period, "s, > 0.");

  module.def("reduce_plant", &reduce_plant, py::arg("loop"), py::arg("axis") = 0,
             "The reduced model of a loop's plant (modal truncation + static correction).");
  module.def(
      "discretize_reduced_model",
      [](const ReducedModel& model, double sample_period) {
        DiscreteReducedModel discrete;
        if (!discretize(model, sample_period, discrete)) {
          throw std::invalid_argument("discretize_reduced_model: sample_period must be > 0 and "
                                      "the model finite");
        }
        return py::make_tuple(discrete.Ad, discrete.Bd);
      },
      py::arg("model"), py::arg("sample_period"), "(Ad, Bd), zero-order hold.");
  module.def(
      "continuous_observer_gain",
      [](const ReducedModel& model, const ObserverNoise& noise) {
        ObserverGain gain;
        if (!continuous_observer_gain(model, noise, gain)) {
          throw std::runtime_error("continuous_observer_gain: the CARE iteration failed");
        }
        return Eigen::MatrixXd(gain);
      },
      py::arg("model"), py::arg("noise"));
  module.def(
      "discrete_observer_gain",
      [](const ReducedModel& model, const ObserverNoise& noise, double sample_period) {
        DiscreteReducedModel discrete;
        ObserverGain gain;
        if (!discretize(model, sample_period, discrete) ||
            !discrete_observer_gain(discrete, model, noise, sample_period, gain)) {
          throw std::runtime_error("discrete_observer_gain: the DARE iteration failed");
        }
        return Eigen::MatrixXd(gain);
      },
      py::arg("model"), py::arg("noise"), py::arg("sample_period"));
  module.def("last_riccati_residual", &last_riccati_residual);
}

}  // namespace phrod::bindings
