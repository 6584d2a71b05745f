#include "phrod/core/validation.hpp"

#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

namespace phrod {

std::string format_value(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.6g", value);
  return buffer;
}

namespace {
std::string with_unit(const std::string& text, const std::string& unit) {
  return unit.empty() ? text : text + " " + unit;
}
}  // namespace

void require_positive(const std::string& name, double value, const std::string& unit) {
  if (!(std::isfinite(value) && value > 0.0)) {
    throw std::invalid_argument(name + " = " + with_unit(format_value(value), unit) +
                                " is invalid: it must be finite and > 0");
  }
}

void require_non_negative(const std::string& name, double value, const std::string& unit) {
  if (!(std::isfinite(value) && value >= 0.0)) {
    throw std::invalid_argument(name + " = " + with_unit(format_value(value), unit) +
                                " is invalid: it must be finite and >= 0");
  }
}

void require_finite(const std::string& name, double value, const std::string& unit) {
  if (!std::isfinite(value)) {
    throw std::invalid_argument(name + " = " + with_unit(format_value(value), unit) +
                                " is invalid: it must be finite");
  }
}

void require_in_range(const std::string& name, double value, double lower, double upper,
                      const std::string& unit) {
  if (!(std::isfinite(value) && value >= lower && value <= upper)) {
    throw std::invalid_argument(name + " = " + with_unit(format_value(value), unit) +
                                " is invalid: it must lie in [" + format_value(lower) + ", " +
                                format_value(upper) + "]");
  }
}

void require_finite(const std::string& name, const Eigen::Ref<const Eigen::MatrixXd>& value,
                    const std::string& unit) {
  for (Eigen::Index i = 0; i < value.rows(); ++i) {
    for (Eigen::Index j = 0; j < value.cols(); ++j) {
      if (!std::isfinite(value(i, j))) {
        std::ostringstream where;
        where << name << "[" << i;
        if (value.cols() > 1) where << ", " << j;
        where << "]";
        throw std::invalid_argument(where.str() + " = " +
                                    with_unit(format_value(value(i, j)), unit) +
                                    " is invalid: every entry must be finite");
      }
    }
  }
}

void require_symmetric_psd(const std::string& name, const Eigen::Ref<const Eigen::MatrixXd>& value,
                           const std::string& unit) {
  require_finite(name, value, unit);
  if (value.rows() != value.cols()) {
    throw std::invalid_argument(name + " is invalid: it must be square, got " +
                                std::to_string(value.rows()) + "x" + std::to_string(value.cols()));
  }
  const double scale = value.cwiseAbs().maxCoeff();
  const double asymmetry = (value - value.transpose()).cwiseAbs().maxCoeff();
  if (asymmetry > 1e-12 * scale) {
    throw std::invalid_argument(
        name + " is invalid: it must be symmetric, but max |B - B'| = " + format_value(asymmetry) +
        " (max |B| = " + format_value(scale) + ")");
  }
  if (scale == 0.0) return;
  const Eigen::MatrixXd symmetric = 0.5 * (value + value.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(symmetric, Eigen::EigenvaluesOnly);
  const double smallest = eigen.eigenvalues().minCoeff();
  if (smallest < -1e-12 * scale) {
    throw std::invalid_argument(name +
                                " is invalid: it must be positive semi-definite, but its "
                                "smallest eigenvalue is " +
                                with_unit(format_value(smallest), unit) + " (< 0)");
  }
}

void require_count(const std::string& name, long value, long lower, long upper) {
  if (value < lower || value > upper) {
    throw std::invalid_argument(name + " = " + std::to_string(value) +
                                " is invalid: it must lie in [" + std::to_string(lower) + ", " +
                                std::to_string(upper) + "]");
  }
}

}  // namespace phrod
