#pragma once
/// @file constants.hpp
/// Mathematical constants shared by every layer (one definition instead of one per file).

namespace phrod {

inline constexpr double kPi = 3.14159265358979323846;

}  // namespace phrod
