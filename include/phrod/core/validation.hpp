#pragma once
/// @file validation.hpp
/// Checks of user input shared by every module. Each throws std::invalid_argument with a
/// sentence that names the parameter, its value and the valid range (Python: ValueError).

#include <Eigen/Dense>
#include <string>

namespace phrod {

/// Formats a double with enough digits to identify it (%.6g).
std::string format_value(double value);

/// Requires a finite value > 0. `name` is the parameter as a user spells it, `unit` its SI unit.
void require_positive(const std::string& name, double value, const std::string& unit);
/// Requires a finite value >= 0.
void require_non_negative(const std::string& name, double value, const std::string& unit);
/// Requires a finite value.
void require_finite(const std::string& name, double value, const std::string& unit);
/// Requires lower <= value <= upper (both finite).
void require_in_range(const std::string& name, double value, double lower, double upper,
                      const std::string& unit);
/// Requires every entry finite.
void require_finite(const std::string& name, const Eigen::Ref<const Eigen::MatrixXd>& value,
                    const std::string& unit);
/// Requires a finite, symmetric (to 1e-12 relative) and positive semi-definite matrix.
void require_symmetric_psd(const std::string& name, const Eigen::Ref<const Eigen::MatrixXd>& value,
                           const std::string& unit);
/// Requires an integer within [lower, upper].
void require_count(const std::string& name, long value, long lower, long upper);

}  // namespace phrod
