// Python binding of the embedded ILC frame buffer (control/learning_buffer.hpp): thin, for the
// tests that hold it to phrod.scenarios.learning's reference and for loops driven from Python.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "bindings.hpp"
#include "phrod/control/learning_buffer.hpp"

namespace py = pybind11;

namespace phrod::bindings {
namespace {

void raise_if(const char* problem) {
  if (problem[0] != '\0') throw std::invalid_argument(std::string("LearningBuffer: ") + problem);
}

}  // namespace

void bind_learning_buffer(py::module_& module) {
  module.attr("LEARNING_MAX_SAMPLES") = kLearningMaxSamples;
  py::class_<LearningBuffer>(module, "LearningBuffer",
                             "The embedded ILC frame buffer: r <- Q (r + L e) between frames "
                             "(control/learning_buffer.hpp).")
      .def(py::init([](int samples, const std::vector<double>& taps, int advance,
                       const std::vector<double>& q_numerator,
                       const std::vector<double>& q_denominator, int window_first,
                       int window_count) {
             if (q_numerator.size() != q_denominator.size()) {
               throw std::invalid_argument(
                   "LearningBuffer: q_numerator has " + std::to_string(q_numerator.size()) +
                   " coefficients and q_denominator " + std::to_string(q_denominator.size()) +
                   "; pad the shorter with zeros");
             }
             auto buffer = std::make_unique<LearningBuffer>();
             LearningBufferConfig config;
             config.samples = samples;
             config.learning_taps = taps.data();
             config.learning_tap_count = static_cast<int>(taps.size());
             config.learning_advance = advance;
             config.q_numerator = q_numerator.data();
             config.q_denominator = q_denominator.data();
             config.q_length = static_cast<int>(q_numerator.size());
             config.window_first = window_first;
             config.window_count = window_count;
             raise_if(buffer->configure(config));
             return buffer;
           }),
           py::arg("samples"), py::arg("taps"), py::arg("advance"),
           py::arg("q_numerator") = std::vector<double>{},
           py::arg("q_denominator") = std::vector<double>{}, py::arg("window_first") = 0,
           py::arg("window_count") = 0)
      .def("load_reference",
           [](LearningBuffer& self, const std::vector<double>& values) {
             raise_if(self.load_reference(values.data(), static_cast<int>(values.size())));
           })
      .def("begin_frame", &LearningBuffer::begin_frame)
      .def("reference",
           [](const LearningBuffer& self, int k) {
             if (k < 0 || k >= self.samples()) {
               throw std::invalid_argument("LearningBuffer.reference: k = " + std::to_string(k) +
                                           " must lie in 0.." + std::to_string(self.samples() - 1));
             }
             return self.reference(k);
           })
      .def("record",
           [](LearningBuffer& self, int k, double error) { raise_if(self.record(k, error)); })
      .def("end_frame",
           [](LearningBuffer& self) {
             FrameError error;
             raise_if(self.end_frame(&error));
             return std::make_pair(error.max_abs, error.rms);
           })
      .def("update", [](LearningBuffer& self) { raise_if(self.update()); })
      .def_property_readonly("update_ready", &LearningBuffer::update_ready)
      .def_property_readonly("samples", &LearningBuffer::samples)
      .def_property_readonly("active_reference", [](const LearningBuffer& self) {
        return py::array_t<double>(self.samples(), self.active_reference());
      });
}

}  // namespace phrod::bindings
