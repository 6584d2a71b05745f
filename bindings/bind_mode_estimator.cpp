// Python binding of the on-line mode estimator (control/mode_estimator.hpp) and of the model
// refresh (control/model_refresh.hpp): thin, for phrod.identification.mode_estimation and the
// tests.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "phrod/control/mode_estimator.hpp"
#include "phrod/control/model_refresh.hpp"
#include "phrod/core/validation.hpp"

namespace py = pybind11;

namespace phrod::bindings {
namespace {

std::string describe(const ModeEstimatorConfig& c) {
  return "sample_period = " + format_value(c.sample_period) +
         ", decimation = " + std::to_string(c.decimation) +
         ", tube_decimation = " + std::to_string(c.tube_decimation) +
         ", latency_periods = " + std::to_string(c.latency_periods) +
         ", forgetting_factor = " + format_value(c.forgetting_factor) +
         ", initial_covariance = " + format_value(c.initial_covariance) +
         ", covariance_limit = " + format_value(c.covariance_limit) +
         ", excitation_threshold = " + format_value(c.excitation_threshold) +
         ", sensor_noise = " + format_value(c.sensor_noise) +
         ", position_scale = " + format_value(c.position_scale) +
         ", voltage_scale = " + format_value(c.voltage_scale) +
         ", first_mode_hz = " + format_value(c.first_mode_hz) +
         ", first_mode_damping_ratio = " + format_value(c.first_mode_damping_ratio) +
         ", static_gain = " + format_value(c.static_gain) +
         ", tube_frequency_hz = " + format_value(c.tube_frequency_hz) +
         ", tube_damping_ratio = " + format_value(c.tube_damping_ratio) +
         ", tube_filter_hz = " + format_value(c.tube_filter_hz) +
         ", out_of_band_limit = " + format_value(c.out_of_band_limit);
}

py::dict as_dict(const ModeEstimate& e) {
  py::dict d;
  d["first_mode_hz"] = e.first_mode_hz;
  d["first_mode_hz_standard_error"] = e.first_mode_hz_standard_error;
  d["first_mode_damping_ratio"] = e.first_mode_damping_ratio;
  d["first_mode_damping_ratio_standard_error"] = e.first_mode_damping_ratio_standard_error;
  d["static_gain_m_per_v"] = e.static_gain;
  d["static_gain_m_per_v_standard_error"] = e.static_gain_standard_error;
  d["tube_frequency_hz"] = e.tube_frequency_hz;
  d["tube_damping_ratio"] = e.tube_damping_ratio;
  d["mode_excitation"] = e.mode_excitation;
  d["tube_excitation"] = e.tube_excitation;
  d["out_of_band_share"] = e.out_of_band_share;
  d["mode_updates"] = e.mode_updates;
  d["tube_updates"] = e.tube_updates;
  d["steps"] = e.steps;
  d["status"] = e.status;
  return d;
}

}  // namespace

void bind_mode_estimator(py::module_& module) {
  py::dict bits;
  bits["mode_not_excited"] = static_cast<int>(kEstimatorModeNotExcited);
  bits["tube_not_excited"] = static_cast<int>(kEstimatorTubeNotExcited);
  bits["mode_not_resonant"] = static_cast<int>(kEstimatorModeNotResonant);
  bits["tube_unstable"] = static_cast<int>(kEstimatorTubeUnstable);
  bits["sample_skipped"] = static_cast<int>(kEstimatorSampleSkipped);
  bits["rejected"] = static_cast<int>(kEstimatorRejected);
  bits["covariance_bounded"] = static_cast<int>(kEstimatorCovarianceBounded);
  bits["mode_from_prior"] = static_cast<int>(kEstimatorModeFromPrior);
  bits["gain_from_prior"] = static_cast<int>(kEstimatorGainFromPrior);
  bits["out_of_band"] = static_cast<int>(kEstimatorOutOfBand);
  module.attr("ESTIMATOR_STATUS_BITS") = bits;

  py::class_<ModeEstimator>(module, "ModeEstimator",
                            "On-line RLS estimate of the first bending mode and the tube's "
                            "static gain (control/mode_estimator.hpp). SI.")
      .def(py::init([](double sample_period, int decimation, int tube_decimation,
                       int latency_periods, double forgetting_factor, double initial_covariance,
                       double covariance_limit, double excitation_threshold, double sensor_noise,
                       double position_scale, double voltage_scale, double first_mode_hz,
                       double first_mode_damping_ratio, double static_gain,
                       double tube_frequency_hz, double tube_damping_ratio, double tube_filter_hz,
                       double out_of_band_limit) {
             ModeEstimatorConfig c;
             c.sample_period = sample_period;
             c.decimation = decimation;
             c.tube_decimation = tube_decimation;
             c.latency_periods = latency_periods;
             c.forgetting_factor = forgetting_factor;
             c.initial_covariance = initial_covariance;
             c.covariance_limit = covariance_limit;
             c.excitation_threshold = excitation_threshold;
             c.sensor_noise = sensor_noise;
             c.position_scale = position_scale;
             c.voltage_scale = voltage_scale;
             c.first_mode_hz = first_mode_hz;
             c.first_mode_damping_ratio = first_mode_damping_ratio;
             c.static_gain = static_gain;
             c.tube_frequency_hz = tube_frequency_hz;
             c.tube_damping_ratio = tube_damping_ratio;
             c.tube_filter_hz = tube_filter_hz;
             c.out_of_band_limit = out_of_band_limit;
             auto estimator = std::make_unique<ModeEstimator>();
             const char* problem = estimator->configure(c);
             if (problem[0] != '\0') {
               throw std::invalid_argument(std::string("ModeEstimator: ") + problem + "; got " +
                                           describe(c));
             }
             return estimator;
           }),
           py::arg("sample_period") = ModeEstimatorConfig{}.sample_period,
           py::arg("decimation") = ModeEstimatorConfig{}.decimation,
           py::arg("tube_decimation") = ModeEstimatorConfig{}.tube_decimation,
           py::arg("latency_periods") = ModeEstimatorConfig{}.latency_periods,
           py::arg("forgetting_factor") = ModeEstimatorConfig{}.forgetting_factor,
           py::arg("initial_covariance") = ModeEstimatorConfig{}.initial_covariance,
           py::arg("covariance_limit") = ModeEstimatorConfig{}.covariance_limit,
           py::arg("excitation_threshold") = ModeEstimatorConfig{}.excitation_threshold,
           py::arg("sensor_noise") = ModeEstimatorConfig{}.sensor_noise,
           py::arg("position_scale") = ModeEstimatorConfig{}.position_scale,
           py::arg("voltage_scale") = ModeEstimatorConfig{}.voltage_scale,
           py::arg("first_mode_hz") = ModeEstimatorConfig{}.first_mode_hz,
           py::arg("first_mode_damping_ratio") = ModeEstimatorConfig{}.first_mode_damping_ratio,
           py::arg("static_gain") = ModeEstimatorConfig{}.static_gain,
           py::arg("tube_frequency_hz") = ModeEstimatorConfig{}.tube_frequency_hz,
           py::arg("tube_damping_ratio") = ModeEstimatorConfig{}.tube_damping_ratio,
           py::arg("tube_filter_hz") = ModeEstimatorConfig{}.tube_filter_hz,
           py::arg("out_of_band_limit") = ModeEstimatorConfig{}.out_of_band_limit)
      .def("step", &ModeEstimator::step, py::arg("voltage"), py::arg("tube"), py::arg("tip"),
           "One control period; returns this step's status bits.")
      .def(
          "run",
          [](ModeEstimator& self, const Eigen::VectorXd& voltage, const Eigen::VectorXd& tube,
             const Eigen::VectorXd& tip) {
            if (voltage.size() != tube.size() || voltage.size() != tip.size()) {
              throw std::invalid_argument(
                  "ModeEstimator.run: voltage, tube and tip must have the same length; got " +
                  std::to_string(voltage.size()) + ", " + std::to_string(tube.size()) + ", " +
                  std::to_string(tip.size()));
            }
            const Eigen::Index n = voltage.size();
            std::vector<double> columns[9];
            std::vector<long> steps;
            std::vector<std::uint32_t> status;
            const int every = self.config().decimation;
            for (Eigen::Index k = 0; k < n; ++k) {
              self.step(voltage[k], tube[k], tip[k]);
              if ((k + 1) % every != 0 && k + 1 != n) continue;
              const ModeEstimate& e = self.estimate();
              const double values[9] = {e.first_mode_hz,
                                        e.first_mode_hz_standard_error,
                                        e.first_mode_damping_ratio,
                                        e.first_mode_damping_ratio_standard_error,
                                        e.static_gain,
                                        e.static_gain_standard_error,
                                        e.mode_excitation,
                                        e.tube_excitation,
                                        e.out_of_band_share};
              for (int c = 0; c < 9; ++c) columns[c].push_back(values[c]);
              steps.push_back(static_cast<long>(k));
              status.push_back(e.status);
            }
            const char* names[9] = {"first_mode_hz",
                                    "first_mode_hz_standard_error",
                                    "first_mode_damping_ratio",
                                    "first_mode_damping_ratio_standard_error",
                                    "static_gain_m_per_v",
                                    "static_gain_m_per_v_standard_error",
                                    "mode_excitation",
                                    "tube_excitation",
                                    "out_of_band_share"};
            py::dict history;
            for (int c = 0; c < 9; ++c) history[names[c]] = py::array(py::cast(columns[c]));
            history["step"] = py::array(py::cast(steps));
            history["status"] = py::array(py::cast(status));
            return history;
          },
          py::arg("voltage"), py::arg("tube"), py::arg("tip"),
          "Steps over whole records; the estimate after every update period (dict of arrays).")
      .def("reset", &ModeEstimator::reset)
      .def_property_readonly("estimate",
                             [](const ModeEstimator& self) { return as_dict(self.estimate()); })
      .def_property_readonly("mode_parameters",
                             [](const ModeEstimator& self) {
                               return Eigen::VectorXd(self.mode_model().theta());
                             })
      .def_property_readonly("tube_parameters",
                             [](const ModeEstimator& self) {
                               return Eigen::VectorXd(self.tube_model().theta());
                             })
      .def_property_readonly(
          "tube_compensated_parameters",
          [](const ModeEstimator& self) -> py::object {
            phrod::RlsVector theta;
            phrod::RlsMatrix covariance;
            if (!self.tube_model().bias_compensated(theta, covariance)) return py::none();
            return py::cast(Eigen::VectorXd(theta));
          },
          "The tube model's bias-compensated parameters (None before an update or when the "
          "compensation is singular).");

  module.def(
      "refresh_reduced_model",
      [](const ReducedModel& model, double first_mode_hz, double first_mode_damping_ratio,
         double stiffness) {
        ReducedModel refreshed;
        if (!refresh_reduced_model(model, first_mode_hz, first_mode_damping_ratio, stiffness,
                                   refreshed)) {
          throw std::invalid_argument(
              "refresh_reduced_model: first_mode_hz = " + format_value(first_mode_hz) +
              ", first_mode_damping_ratio = " + format_value(first_mode_damping_ratio) +
              ", stiffness = " + format_value(stiffness) +
              ": the frequency must be finite (<= 0 keeps the model's), the damping in (0, 1), "
              "the stiffness finite (<= 0 keeps the model's), and the bending pair reachable");
        }
        return refreshed;
      },
      py::arg("model"), py::arg("first_mode_hz"), py::arg("first_mode_damping_ratio"),
      py::arg("stiffness"),
      "The reduced model with its bending pair moved to the estimate and K set "
      "(model_refresh.hpp).");
}

}  // namespace phrod::bindings
