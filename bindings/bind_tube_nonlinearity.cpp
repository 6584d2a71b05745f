// Python bindings of the tube's nonlinear parts: the Prandtl-Ishlinskii operator and its
// inverse, the creep operator and its logarithmic-law fit, and the actuator chain
// (control/tube_nonlinearity.hpp). Batch evaluations run in C++ for the identification.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <vector>

#include "bindings.hpp"
#include "phrod/control/bouc_wen.hpp"
#include "phrod/control/creep.hpp"
#include "phrod/control/dielectric_relaxation.hpp"
#include "phrod/control/hysteresis.hpp"
#include "phrod/control/tube_nonlinearity.hpp"
#include "phrod/core/validation.hpp"

namespace py = pybind11;

namespace phrod::bindings {
namespace {

template <size_t N>
std::vector<double> head(const std::array<double, N>& values, int count) {
  return std::vector<double>(values.begin(), values.begin() + count);
}

CreepParams creep_from_vectors(const std::vector<double>& weights,
                               const std::vector<double>& time_constants) {
  if (weights.size() != time_constants.size()) {
    throw std::invalid_argument("CreepParams: weights has " + std::to_string(weights.size()) +
                                " entries and time_constants " +
                                std::to_string(time_constants.size()) + "; they must be equal");
  }
  require_count("CreepParams.term_count", static_cast<long>(weights.size()), 0, kMaxCreepTerms);
  CreepParams params;
  params.term_count = static_cast<int>(weights.size());
  for (int k = 0; k < params.term_count; ++k) {
    params.weights[k] = weights[k];
    params.time_constants[k] = time_constants[k];
  }
  params.validate();
  return params;
}

Eigen::VectorXd checked_series(const Eigen::VectorXd& values, const char* name) {
  if (values.size() == 0) throw std::invalid_argument(std::string(name) + " is empty");
  require_finite(name, values, "");
  return values;
}

// One value per sample of `series` from a tube map stepped from rest: `per_sample(tube, x)`.
template <typename PerSample>
Eigen::VectorXd tube_series(const TubeNonlinearityParams& params, double sample_period,
                            const Eigen::VectorXd& series, const char* name, PerSample per_sample) {
  checked_series(series, name);
  TubeNonlinearity tube(params, sample_period);
  Eigen::VectorXd out(series.size());
  for (Eigen::Index k = 0; k < series.size(); ++k) out[k] = per_sample(tube, series[k]);
  return out;
}

}  // namespace

void bind_tube_nonlinearity(py::module_& module) {
  py::class_<PrandtlIshlinskiiParams>(
      module, "PrandtlIshlinskiiParams",
      "A Prandtl-Ishlinskii operator: play thresholds r (r_0 = 0, increasing; the input's unit) "
      "and weights w (w_0 > 0, every partial sum > 0). The default is the identity.")
      .def(py::init(&PrandtlIshlinskiiParams::from_vectors), py::arg("thresholds"),
           py::arg("weights"))
      .def(py::init<>())
      .def_readonly("play_count", &PrandtlIshlinskiiParams::play_count)
      .def_property_readonly("thresholds",
                             [](const PrandtlIshlinskiiParams& p) {
                               return head(p.thresholds, p.play_count);
                             })
      .def_property_readonly(
          "weights", [](const PrandtlIshlinskiiParams& p) { return head(p.weights, p.play_count); })
      .def("inverse", &inverse_prandtl_ishlinskii,
           "The exact inverse operator's parameters (Kuhnen), again a PI operator.")
      .def("__repr__", [](const PrandtlIshlinskiiParams& p) {
        return "PrandtlIshlinskiiParams(thresholds=" +
               py::repr(py::cast(head(p.thresholds, p.play_count))).cast<std::string>() +
               ", weights=" +
               py::repr(py::cast(head(p.weights, p.play_count))).cast<std::string>() + ")";
      });

  py::class_<PrandtlIshlinskii>(module, "PrandtlIshlinskii",
                                "A PI operator with its plays' states.")
      .def(py::init<const PrandtlIshlinskiiParams&, double>(), py::arg("params"),
           py::arg("initial_input") = 0.0)
      .def("step", &PrandtlIshlinskii::step, py::arg("input"))
      .def("evaluate", &PrandtlIshlinskii::evaluate, py::arg("input"))
      .def(
          "run",
          [](PrandtlIshlinskii& self, const Eigen::VectorXd& inputs) {
            Eigen::VectorXd outputs(inputs.size());
            for (Eigen::Index k = 0; k < inputs.size(); ++k) outputs[k] = self.step(inputs[k]);
            return outputs;
          },
          py::arg("inputs"), "Steps through a sequence; returns the outputs.")
      .def_property_readonly("output", &PrandtlIshlinskii::output)
      .def_property_readonly("params", &PrandtlIshlinskii::params)
      .def_property_readonly("dissipated_energy", &PrandtlIshlinskii::dissipated_energy);

  module.def(
      "play_outputs",
      [](const std::vector<double>& thresholds, const Eigen::VectorXd& inputs,
         double initial_input) {
        // Each play from rest at initial_input: the columns of the PI regression (the output is
        // linear in the weights).
        checked_series(inputs, "play_outputs inputs");
        PrandtlIshlinskiiParams params = PrandtlIshlinskiiParams::from_vectors(
            thresholds, std::vector<double>(thresholds.size(), 1.0));
        PrandtlIshlinskii pi(params, initial_input);
        Eigen::MatrixXd columns(inputs.size(), params.play_count);
        for (Eigen::Index k = 0; k < inputs.size(); ++k) {
          pi.step(inputs[k]);
          for (int i = 0; i < params.play_count; ++i) columns(k, i) = pi.play_states()[i];
        }
        return columns;
      },
      py::arg("thresholds"), py::arg("inputs"), py::arg("initial_input") = 0.0,
      "The play operators' outputs y_i (T, n) for an input sequence, each play from rest at "
      "initial_input: the PI output is columns @ weights.");

  py::class_<CreepParams>(module, "CreepParams",
                          "A linear creep operator: weights c_k and time constants tau_k (s). "
                          "The default has no term.")
      .def(py::init(&creep_from_vectors), py::arg("weights"), py::arg("time_constants"))
      .def(py::init<>())
      .def_readonly("term_count", &CreepParams::term_count)
      .def_property_readonly("weights",
                             [](const CreepParams& p) { return head(p.weights, p.term_count); })
      .def_property_readonly("time_constants",
                             [](const CreepParams& p) {
                               return head(p.time_constants, p.term_count);
                             })
      .def("__repr__", [](const CreepParams& p) {
        return "CreepParams(weights=" +
               py::repr(py::cast(head(p.weights, p.term_count))).cast<std::string>() +
               ", time_constants=" +
               py::repr(py::cast(head(p.time_constants, p.term_count))).cast<std::string>() + ")";
      });

  module.def(
      "fit_logarithmic_creep",
      [](double gamma, double t0, double t_min, double t_max, int term_count) {
        const CreepFit fit = fit_logarithmic_creep(gamma, t0, t_min, t_max, term_count);
        py::dict out;
        out["params"] = fit.params;
        out["gain"] = fit.gain;
        out["max_error"] = fit.max_error;
        return out;
      },
      py::arg("gamma"), py::arg("t0"), py::arg("t_min"), py::arg("t_max"), py::arg("term_count"),
      "Relaxation terms fitted to the logarithmic creep law y0 (1 + gamma log10(t / t0)).");

  py::class_<BoucWenParams>(
      module, "BoucWenParams",
      "A Bouc-Wen element: dh/dt = a dV/dt - beta |dV/dt| |h|^(n-1) h - gamma dV/dt |h|^n (h in "
      "V; beta, gamma in V^-n), subtracted from the PI output. The default (a = 0) is off.")
      .def(py::init([](double a, double beta, double gamma, double exponent) {
             BoucWenParams params{a, beta, gamma, exponent};
             params.validate();
             return params;
           }),
           py::kw_only(), py::arg("a") = 0.0, py::arg("beta") = 0.0, py::arg("gamma") = 0.0,
           py::arg("exponent") = 1.0)
      .def_readonly("a", &BoucWenParams::a)
      .def_readonly("beta", &BoucWenParams::beta)
      .def_readonly("gamma", &BoucWenParams::gamma)
      .def_readonly("exponent", &BoucWenParams::exponent)
      .def_property_readonly("is_off", &BoucWenParams::is_off)
      .def_property_readonly("bound", &BoucWenParams::bound)
      .def("__repr__", [](const BoucWenParams& p) {
        return "BoucWenParams(a=" + format_value(p.a) + ", beta=" + format_value(p.beta) +
               ", gamma=" + format_value(p.gamma) + ", exponent=" + format_value(p.exponent) + ")";
      });

  py::class_<BoucWen>(module, "BoucWen", "A Bouc-Wen element with its state h (V).")
      .def(py::init<const BoucWenParams&, double>(), py::arg("params"),
           py::arg("initial_input") = 0.0)
      .def("step", &BoucWen::step, py::arg("input"))
      .def(
          "run",
          [](BoucWen& self, const Eigen::VectorXd& inputs) {
            Eigen::VectorXd outputs(inputs.size());
            for (Eigen::Index k = 0; k < inputs.size(); ++k) outputs[k] = self.step(inputs[k]);
            return outputs;
          },
          py::arg("inputs"), "Steps through a sequence; returns h after each sample.")
      .def_property_readonly("hysteretic_voltage", &BoucWen::hysteretic_voltage)
      .def_property_readonly("dissipated_energy", &BoucWen::dissipated_energy);

  py::class_<DielectricRelaxationParams>(
      module, "DielectricRelaxationParams",
      "The tube's dielectric relaxation: a fraction c of the response builds up with the time "
      "constant tau (s). The default (fraction = 0) is off.")
      .def(py::init([](double fraction, double time_constant) {
             DielectricRelaxationParams params{fraction, time_constant};
             params.validate();
             return params;
           }),
           py::kw_only(), py::arg("fraction") = 0.0, py::arg("time_constant") = 0.0)
      .def_readonly("fraction", &DielectricRelaxationParams::fraction)
      .def_readonly("time_constant", &DielectricRelaxationParams::time_constant)
      .def_property_readonly("is_off", &DielectricRelaxationParams::is_off)
      .def("__repr__", [](const DielectricRelaxationParams& p) {
        return "DielectricRelaxationParams(fraction=" + format_value(p.fraction) +
               ", time_constant=" + format_value(p.time_constant) + ")";
      });

  py::class_<TubeNonlinearityParams>(
      module, "TubeNonlinearityParams",
      "The tube's voltage -> effective-voltage map: hysteresis (PI), creep, axis gain. The "
      "default is the identity (the thesis's linear tube).")
      .def(py::init([](const PrandtlIshlinskiiParams& hysteresis, const CreepParams& creep,
                       double gain, const BoucWenParams& bouc_wen,
                       const DielectricRelaxationParams& relaxation) {
             TubeNonlinearityParams params{hysteresis, creep, gain, bouc_wen, relaxation};
             params.validate();
             return params;
           }),
           py::kw_only(), py::arg("hysteresis") = PrandtlIshlinskiiParams{},
           py::arg("creep") = CreepParams{}, py::arg("gain") = 1.0,
           py::arg("bouc_wen") = BoucWenParams{},
           py::arg("relaxation") = DielectricRelaxationParams{})
      .def_readonly("hysteresis", &TubeNonlinearityParams::hysteresis)
      .def_readonly("creep", &TubeNonlinearityParams::creep)
      .def_readonly("gain", &TubeNonlinearityParams::gain)
      .def_readonly("bouc_wen", &TubeNonlinearityParams::bouc_wen)
      .def_readonly("relaxation", &TubeNonlinearityParams::relaxation)
      .def_property_readonly("is_identity", &TubeNonlinearityParams::is_identity)
      .def_property_readonly("has_rate_dependent_part",
                             &TubeNonlinearityParams::has_rate_dependent_part)
      .def("__repr__", [](const TubeNonlinearityParams& p) {
        std::string text = "TubeNonlinearityParams(hysteresis=" +
                           py::repr(py::cast(p.hysteresis)).cast<std::string>() +
                           ", creep=" + py::repr(py::cast(p.creep)).cast<std::string>() +
                           ", gain=" + py::repr(py::cast(p.gain)).cast<std::string>();
        if (!p.bouc_wen.is_off()) {
          text += ", bouc_wen=" + py::repr(py::cast(p.bouc_wen)).cast<std::string>();
        }
        if (!p.relaxation.is_off()) {
          text += ", relaxation=" + py::repr(py::cast(p.relaxation)).cast<std::string>();
        }
        return text + ")";
      });

  py::class_<TubeNonlinearity>(module, "TubeNonlinearity",
                               "The tube's map with its memory, at a fixed sample period.")
      .def(py::init<const TubeNonlinearityParams&, double>(), py::arg("params"),
           py::arg("sample_period"))
      .def("step", &TubeNonlinearity::step, py::arg("voltage"))
      .def("preview", &TubeNonlinearity::preview, py::arg("voltage"))
      .def("inverse", &TubeNonlinearity::inverse, py::arg("effective_voltage"))
      .def_property_readonly("effective_voltage", &TubeNonlinearity::effective_voltage)
      .def_property_readonly("voltage", &TubeNonlinearity::voltage)
      .def_property_readonly("dissipated_energy", &TubeNonlinearity::dissipated_energy)
      .def_property_readonly("params", &TubeNonlinearity::params)
      .def(
          "run",
          [](TubeNonlinearity& self, const Eigen::VectorXd& voltages) {
            Eigen::VectorXd outputs(voltages.size());
            for (Eigen::Index k = 0; k < voltages.size(); ++k) {
              outputs[k] = self.step(voltages[k]);
            }
            return outputs;
          },
          py::arg("voltages"), "Steps through a sequence; returns the held effective voltages.");

  module.def(
      "tube_nonlinearity_response",
      [](const TubeNonlinearityParams& params, double sample_period,
         const Eigen::VectorXd& voltages) {
        return tube_series(params, sample_period, voltages, "tube_nonlinearity_response voltages",
                           [](TubeNonlinearity& tube, double voltage) {
                             return tube.step(voltage);
                           });
      },
      py::arg("params"), py::arg("sample_period"), py::arg("voltages"),
      "The effective voltage held over each period for a voltage sequence, from rest.");
  module.def(
      "tube_nonlinearity_inverse_response",
      [](const TubeNonlinearityParams& params, double sample_period,
         const Eigen::VectorXd& effective) {
        return tube_series(params, sample_period, effective,
                           "tube_nonlinearity_inverse_response effective",
                           [](TubeNonlinearity& tube, double wanted) {
                             const double voltage = tube.inverse(wanted);
                             tube.step(voltage);  // the model follows the voltage sent
                             return voltage;
                           });
      },
      py::arg("params"), py::arg("sample_period"), py::arg("effective"),
      "The voltages that give an effective-voltage sequence (the exact inverse), from rest.");
}

}  // namespace phrod::bindings
