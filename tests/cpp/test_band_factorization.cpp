// The banded LU behind Radau IIA (cpp/integrators/band_factorization.hpp, internal): solutions
// against Eigen's dense LU, pivoting, singular input, the reordering, and the integrator on the
// rod with the band against KLU; the band with a dense border (bordered_band_factorization.hpp)
// against the dense LU and, on the closed loop, against KLU.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <complex>
#include <numeric>
#include <random>

#include "../../cpp/integrators/band_factorization.hpp"
#include "../../cpp/integrators/bordered_band_factorization.hpp"
#include "phrod/integrators/integrator.hpp"
#include "phrod/loop/closed_loop.hpp"
#include "phrod/rod/phs_rod.hpp"

namespace {

using phrod::internal::BandFactorization;
using phrod::internal::BandProfile;
using Complex = std::complex<double>;

// A random sparse matrix of size n whose entries lie in the band [-kl, ku] after the symmetric
// permutation `order` (order[new] = old), with `fill` of the band's entries present and
// diagonal entries of magnitude in [diagonal, 2 diagonal] (small: pivoting needed).
template <typename Scalar>
Eigen::SparseMatrix<Scalar> random_band(int n, int kl, int ku, double fill, double diagonal,
                                        const std::vector<int>& order, std::mt19937& rng) {
  std::uniform_real_distribution<double> value(-1.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Eigen::Triplet<Scalar>> entries;
  for (int col = 0; col < n; ++col) {
    for (int row = std::max(0, col - ku); row <= std::min(n - 1, col + kl); ++row) {
      Scalar entry;
      if constexpr (std::is_same<Scalar, double>::value) {
        entry = value(rng);
      } else {
        entry = Scalar(value(rng), value(rng));
      }
      if (row == col) {
        // Magnitude in [diagonal, 2 diagonal] (a well-conditioned pivot unless diagonal ~ 0).
        entry = entry / std::abs(entry) * diagonal * (1.0 + unit(rng));
      } else if (unit(rng) > fill) {
        continue;
      }
      entries.emplace_back(order[row], order[col], entry);
    }
  }
  Eigen::SparseMatrix<Scalar> matrix(n, n);
  matrix.setFromTriplets(entries.begin(), entries.end());
  matrix.makeCompressed();
  return matrix;
}

std::vector<int> identity_order(int n) {
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  return order;
}

template <typename Scalar>
double relative_solve_error(const Eigen::SparseMatrix<Scalar>& matrix, const BandProfile& profile,
                            std::mt19937& rng, long* interchanges = nullptr) {
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
  using Dense = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  const int n = static_cast<int>(matrix.rows());
  const Eigen::SparseMatrix<double> pattern = matrix.real();
  BandFactorization<Scalar> lu(pattern, profile);
  EXPECT_TRUE(lu.factor(matrix));
  if (interchanges) *interchanges = lu.interchanges;
  std::normal_distribution<double> normal;
  Vector rhs(n);
  for (int i = 0; i < n; ++i) {
    if constexpr (std::is_same<Scalar, double>::value) {
      rhs[i] = normal(rng);
    } else {
      rhs[i] = Scalar(normal(rng), normal(rng));
    }
  }
  Vector solution = rhs;
  lu.solve(solution.data());
  // Twice: the padding of the work vectors must not carry anything from the first solve.
  Vector again = rhs;
  lu.solve(again.data());
  EXPECT_EQ((again - solution).norm(), 0.0);
  const Dense dense = Dense(matrix);
  const Vector reference = dense.partialPivLu().solve(rhs);
  return (solution - reference).norm() / reference.norm();
}

TEST(BandFactorization, SolvesRandomBandedMatricesLikeADenseLu) {
  std::mt19937 rng(7);
  // Narrow and wide bands (the fixed-length kernels up to 32 and the run-time loop beyond),
  // unequal widths, and sizes down to 1.
  const int cases[][3] = {{1, 0, 0},   {2, 1, 1},    {5, 1, 3},     {40, 3, 7}, {240, 11, 11},
                          {97, 13, 2}, {120, 30, 5}, {150, 40, 40}, {60, 0, 4}, {60, 4, 0}};
  for (const auto& c : cases) {
    const int n = c[0], kl = c[1], ku = c[2];
    const auto order = identity_order(n);
    const auto real = random_band<double>(n, kl, ku, 0.7, 4.0, order, rng);
    const auto profile = phrod::internal::band_profile_of(real.real(), order);
    EXPECT_LT(relative_solve_error(real, profile, rng), 1e-11) << n << " " << kl << " " << ku;
    const auto complex = random_band<Complex>(n, kl, ku, 0.7, 4.0, order, rng);
    EXPECT_LT(relative_solve_error(complex, profile, rng), 1e-11) << n << " " << kl << " " << ku;
  }
}

TEST(BandFactorization, PivotsWhenTheDiagonalIsSmallOrZero) {
  std::mt19937 rng(11);
  const int n = 80;
  const auto order = identity_order(n);
  for (double diagonal : {1e-6, 0.0}) {
    const auto real = random_band<double>(n, 5, 6, 1.0, diagonal, order, rng);
    const auto profile = phrod::internal::band_profile_of(real.real(), order);
    long interchanges = 0;
    EXPECT_LT(relative_solve_error(real, profile, rng, &interchanges), 1e-9) << diagonal;
    EXPECT_GT(interchanges, 0) << diagonal;
    const auto complex = random_band<Complex>(n, 5, 6, 1.0, diagonal, order, rng);
    EXPECT_LT(relative_solve_error(complex, profile, rng, &interchanges), 1e-9) << diagonal;
    EXPECT_GT(interchanges, 0) << diagonal;
  }
}

TEST(BandFactorization, SolvingAPairInterleavedEqualsTheTwoSolves) {
  // solve_pair runs the real and the complex substitutions interleaved; each system's
  // arithmetic is unchanged, so the results are bit for bit those of the separate solves. With
  // a near-zero diagonal in the complex matrix only (interchanges, a wider U), the shapes differ
  // and solve_pair falls back to the two solves.
  std::mt19937 rng(5);
  const int n = 120;
  const auto order = identity_order(n);
  for (double complex_diagonal : {4.0, 1e-9}) {
    const auto real = random_band<double>(n, 11, 11, 0.8, 4.0, order, rng);
    Eigen::SparseMatrix<Complex> complex = real.cast<Complex>();
    std::normal_distribution<double> normal;
    for (int col = 0; col < n; ++col) {
      for (Eigen::SparseMatrix<Complex>::InnerIterator it(complex, col); it; ++it) {
        it.valueRef() = it.row() == col ? Complex(complex_diagonal, 0.5 * complex_diagonal)
                                        : Complex(normal(rng), normal(rng));
      }
    }
    const Eigen::SparseMatrix<double> pattern = real;
    const auto profile = phrod::internal::band_profile_of(pattern, order);
    BandFactorization<double> real_lu(pattern, profile);
    BandFactorization<Complex> complex_lu(pattern, profile);
    ASSERT_TRUE(real_lu.factor(real));
    ASSERT_TRUE(complex_lu.factor(complex));
    if (complex_diagonal < 1.0) {
      EXPECT_GT(complex_lu.interchanges, 0);  // the fallback
    } else {
      EXPECT_EQ(real_lu.interchanges + complex_lu.interchanges, 0);  // the interleaved path
    }
    Eigen::VectorXd real_rhs = Eigen::VectorXd::Random(n);
    Eigen::VectorXcd complex_rhs = Eigen::VectorXcd::Random(n);
    Eigen::VectorXd real_separate = real_rhs, real_paired = real_rhs;
    Eigen::VectorXcd complex_separate = complex_rhs, complex_paired = complex_rhs;
    real_lu.solve(real_separate.data());
    complex_lu.solve(complex_separate.data());
    phrod::internal::solve_pair(real_lu, real_paired.data(), complex_lu, complex_paired.data());
    EXPECT_EQ((real_paired - real_separate).cwiseAbs().maxCoeff(), 0.0) << complex_diagonal;
    EXPECT_EQ((complex_paired - complex_separate).cwiseAbs().maxCoeff(), 0.0) << complex_diagonal;
    // And the paired solutions solve their systems.
    const Eigen::MatrixXd dense_real = Eigen::MatrixXd(real);
    const Eigen::MatrixXcd dense_complex = Eigen::MatrixXcd(complex);
    EXPECT_LT((dense_real * real_paired - real_rhs).norm(),
              1e-12 * real_rhs.norm() * dense_real.norm());
    EXPECT_LT((dense_complex * complex_paired - complex_rhs).norm(),
              1e-10 * complex_rhs.norm() * dense_complex.norm());
  }
}

TEST(BandFactorization, ReportsASingularMatrix) {
  // A zero column: no pivot.
  Eigen::SparseMatrix<double> matrix(3, 3);
  matrix.insert(0, 0) = 1.0;
  matrix.insert(1, 1) = 0.0;
  matrix.insert(2, 1) = 0.0;
  matrix.insert(2, 2) = 2.0;
  matrix.makeCompressed();
  BandFactorization<double> lu(matrix, phrod::internal::band_profile_of(matrix, identity_order(3)));
  EXPECT_FALSE(lu.factor(matrix));
}

TEST(BandFactorization, ReverseCuthillMcKeeRecoversAScrambledBand) {
  std::mt19937 rng(3);
  const int n = 200, kl = 4, ku = 4;
  std::vector<int> scrambled = identity_order(n);
  std::shuffle(scrambled.begin(), scrambled.end(), rng);
  const auto matrix = random_band<double>(n, kl, ku, 1.0, 4.0, scrambled, rng);
  const auto natural = phrod::internal::band_profile_of(matrix, identity_order(n));
  const auto best = phrod::internal::best_band_profile(matrix);
  EXPECT_GT(natural.lower, 50);  // the scrambled order has a wide band
  // RCM on a banded graph: within a small factor of the original band.
  EXPECT_LE(best.lower, 2 * kl);
  EXPECT_LE(best.upper, 2 * ku);
  EXPECT_LT(relative_solve_error(matrix, best, rng), 1e-11);
}

TEST(BandFactorization, FindsTheRodsBandAndTheAutomaticRuleTakesIt) {
  phrod::PhsRodOptions options;
  options.elements = 20;
  const phrod::PhsRod rod(phrod::RodParams::fiber(), options);
  const auto& pattern = rod.jacobian_pattern();
  // Independent reference: per grid index the states (x1, x3, x2, x4), strains first. Strain
  // rows couple to the momenta of their own and the previous index, momentum rows to the
  // strains of their own and the next index, so the band is 11 wide on both sides.
  std::vector<int> by_hand;
  const int within[12] = {0, 1, 2, 6, 7, 8, 3, 4, 5, 9, 10, 11};
  for (int k = 0; k < options.elements; ++k) {
    for (int i : within) by_hand.push_back(12 * k + i);
  }
  const auto hand = phrod::internal::band_profile_of(pattern, by_hand);
  EXPECT_EQ(hand.lower, 11);
  EXPECT_EQ(hand.upper, 11);
  const auto best = phrod::internal::best_band_profile(pattern);
  EXPECT_LE(best.factor_cost(), hand.factor_cost());
  EXPECT_TRUE(phrod::internal::band_is_preferable(best, pattern.nonZeros()));
  // A pattern with one dense row and column (an actuator state coupled to every node) is not.
  std::vector<Eigen::Triplet<double>> entries;
  const int n = 200;
  for (int i = 0; i < n; ++i) {
    entries.emplace_back(i, i, 1.0);
    if (i > 0) entries.emplace_back(i, i - 1, 1.0);
    entries.emplace_back(i, n - 1, 1.0);
    entries.emplace_back(n - 1, i, 1.0);
  }
  Eigen::SparseMatrix<double> arrow(n, n);
  arrow.setFromTriplets(entries.begin(), entries.end());
  arrow.makeCompressed();
  const auto arrow_profile = phrod::internal::best_band_profile(arrow);
  EXPECT_FALSE(phrod::internal::band_is_preferable(arrow_profile, arrow.nonZeros()));
  // Nor is the closed loop's (rod, tube and controller states), which keeps KLU.
  const phrod::ClosedLoop loop(phrod::RodParams::fiber(), phrod::ClosedLoopOptions{});
  const auto& loop_pattern = loop.jacobian_pattern();
  EXPECT_FALSE(phrod::internal::band_is_preferable(phrod::internal::best_band_profile(loop_pattern),
                                                   loop_pattern.nonZeros()));
}

TEST(BandFactorization, RadauWithTheBandMatchesRadauWithKlu) {
  // The fibre release, n = 20, 0.2 s: the linear solver changes only round-off in the Newton
  // corrections, so both runs take the same steps and agree far below the tolerance.
  phrod::PhsReleaseOptions release;
  release.tip_force = Eigen::Vector3d(-1.6396e-6, 0.0, 0.0);
  release.elements = 20;
  release.duration = 0.2;
  release.integrator.method = phrod::IntegratorMethod::kRadau;
  release.integrator.rtol = 1e-6;
  release.integrator.linear_solver = phrod::LinearSolverKind::kKlu;
  const auto klu = phrod::simulate_phs_release(phrod::RodParams::fiber(), release);
  release.integrator.linear_solver = phrod::LinearSolverKind::kBand;
  const auto band = phrod::simulate_phs_release(phrod::RodParams::fiber(), release);
  release.integrator.linear_solver = phrod::LinearSolverKind::kAuto;
  const auto automatic = phrod::simulate_phs_release(phrod::RodParams::fiber(), release);
  EXPECT_EQ(band.stats.steps, klu.stats.steps);
  const double amplitude = klu.tip_position.col(0).cwiseAbs().maxCoeff();
  EXPECT_LT((band.tip_position - klu.tip_position).cwiseAbs().maxCoeff(), 1e-8 * amplitude);
  EXPECT_EQ((automatic.tip_position - band.tip_position).cwiseAbs().maxCoeff(), 0.0);
}

}  // namespace

namespace {

// A banded matrix of size n - border (random_band) with `border` dense trailing rows and
// columns; the border's diagonal dominates its rows so the Schur complement is regular.
template <typename Scalar>
Eigen::SparseMatrix<Scalar> random_bordered(int n, int border, std::mt19937& rng) {
  const int core = n - border;
  const auto band = random_band<Scalar>(core, 5, 7, 0.8, 4.0, identity_order(core), rng);
  std::uniform_real_distribution<double> value(-1.0, 1.0);
  auto draw = [&]() -> Scalar {
    if constexpr (std::is_same<Scalar, double>::value) {
      return value(rng);
    } else {
      return Scalar(value(rng), value(rng));
    }
  };
  std::vector<Eigen::Triplet<Scalar>> entries;
  for (int col = 0; col < core; ++col) {
    for (typename Eigen::SparseMatrix<Scalar>::InnerIterator it(band, col); it; ++it) {
      entries.emplace_back(it.row(), col, it.value());
    }
  }
  for (int b = core; b < n; ++b) {
    for (int i = 0; i < n; ++i) {
      entries.emplace_back(b, i, i == b ? Scalar(3.0 * n) : draw());   // dense border row
      if (i < core && i % 3 == 0) entries.emplace_back(i, b, draw());  // sparse border column
    }
  }
  Eigen::SparseMatrix<Scalar> matrix(n, n);
  matrix.setFromTriplets(entries.begin(), entries.end());
  matrix.makeCompressed();
  return matrix;
}

template <typename Scalar>
double bordered_solve_error(const Eigen::SparseMatrix<Scalar>& matrix, int border) {
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
  using Dense = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  const Eigen::SparseMatrix<double> pattern = matrix.real();
  phrod::internal::BorderedBandFactorization<Scalar> lu(pattern, border);
  EXPECT_TRUE(lu.factor(matrix));
  const Vector rhs = Vector::Random(matrix.rows());
  Vector solution = rhs;
  lu.solve(solution.data());
  const Vector reference = Dense(matrix).partialPivLu().solve(rhs);
  return (solution - reference).norm() / reference.norm();
}

}  // namespace

TEST(BorderedBandFactorization, SolvesBandedMatricesWithADenseBorderLikeADenseLu) {
  std::mt19937 rng(13);
  for (const int border : {1, 4, 12}) {
    const auto real = random_bordered<double>(150, border, rng);
    // The smallest border that leaves a narrow band is found from the pattern.
    EXPECT_EQ(phrod::internal::bordered_band_border(real), border);
    EXPECT_LT(bordered_solve_error(real, border), 1e-11) << border;
    const auto complex = random_bordered<Complex>(150, border, rng);
    EXPECT_LT(bordered_solve_error(complex, border), 1e-11) << border;
  }
  // A singular border (a zero border row and column apart from a zero diagonal) is reported.
  Eigen::SparseMatrix<double> singular = random_bordered<double>(40, 2, rng);
  for (int col = 0; col < 40; ++col) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(singular, col); it; ++it) {
      if (it.row() == 39 || col == 39) it.valueRef() = 0.0;
    }
  }
  phrod::internal::BorderedBandFactorization<double> lu(singular, 2);
  EXPECT_FALSE(lu.factor(singular));
}

TEST(BorderedBandFactorization, TheClosedLoopTakesItAndRadauMatchesKlu) {
  // The closed loop's pattern: the rod's band plus the tube's states. With tip feedback the
  // rows of the tube's two momenta depend on every strain: they are the border (the tube's
  // positions couple only to their momenta and stay in the banded block).
  phrod::ClosedLoopOptions options;
  options.elements = 10;
  options.gains.Kt.setConstant(1.0);  // the stable default gains of the scans
  options.gains.bt.setConstant(0.1);
  const phrod::ClosedLoop loop(phrod::RodParams::fiber(), options);
  EXPECT_EQ(phrod::internal::bordered_band_border(loop.jacobian_pattern()), 2);
  // With the observer, its 8 states (rows on every strain through y_tip) join the border.
  phrod::ClosedLoopOptions observed = options;
  observed.feedback = phrod::Feedback::kObserver;
  const phrod::ClosedLoop observer_loop(phrod::RodParams::fiber(), observed);
  EXPECT_EQ(phrod::internal::bordered_band_border(observer_loop.jacobian_pattern()), 10);
  // A 0.3 s spiral with Radau: the bordered band (automatic) and KLU take the same steps and
  // agree far below the tolerance (the linear solver changes only round-off).
  phrod::SpiralOptions spiral;
  spiral.duration = 0.3;
  phrod::IntegratorOptions integrator;
  integrator.method = phrod::IntegratorMethod::kRadau;
  integrator.max_step = 5e-3;
  const auto automatic =
      phrod::simulate_closed_loop(loop, phrod::Trajectory::spiral(spiral), 0.3, 1e-3, integrator);
  integrator.linear_solver = phrod::LinearSolverKind::kKlu;
  const auto klu =
      phrod::simulate_closed_loop(loop, phrod::Trajectory::spiral(spiral), 0.3, 1e-3, integrator);
  EXPECT_EQ(automatic.stats.steps, klu.stats.steps);
  const double amplitude = klu.tip.cwiseAbs().maxCoeff();
  ASSERT_GT(amplitude, 0.0);
  EXPECT_LT((automatic.tip - klu.tip).cwiseAbs().maxCoeff(), 1e-8 * amplitude);
}
