// Python bindings of modal_observer.hpp and reduced_model.hpp: the reduced per-axis model of
// the fibre on the tube, its derivation from the full plant, and the observer's gains.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <stdexcept>

#include "bindings.hpp"
#include "phrod/control/modal_observer.hpp"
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
      .def_property_readonly_static("C", [](py::object) { return Eigen::MatrixXd(ReducedModel::C()); })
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

  py::class_<ObserverNoise>(module, "ObserverNoise", "Noise model of the observer (SI).")
      .def(py::init([](double force_noise, double mode_noise, double sensor_noise,
                       double sample_period) {
             ObserverNoise noise{force_noise, mode_noise, sensor_noise, sample_period};
             const char* problem = noise.check();
             if (problem[0] != '\0') throw std::invalid_argument(problem);
             return noise;
           }),
           py::kw_only(), py::arg("force_noise") = 1e-7, py::arg("mode_noise") = 1e-4,
           py::arg("sensor_noise") = 20e-9, py::arg("sample_period") = 1e-4)
      .def_readwrite("force_noise", &ObserverNoise::force_noise)
      .def_readwrite("mode_noise", &ObserverNoise::mode_noise)
      .def_readwrite("sensor_noise", &ObserverNoise::sensor_noise)
      .def_readwrite("sample_period", &ObserverNoise::sample_period);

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
