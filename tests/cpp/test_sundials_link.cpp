// The build links the SUNDIALS pieces the integrators use: CVODE, IDA, KLU, band. This test
// solves a 3x3 tridiagonal system with both the band and the KLU direct solvers and checks the
// answer against the exact solution x = (1, 2, 3).
#include <gtest/gtest.h>

#include <cvode/cvode.h>
#include <ida/ida.h>
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_band.h>
#include <sunlinsol/sunlinsol_klu.h>
#include <sunmatrix/sunmatrix_band.h>
#include <sunmatrix/sunmatrix_sparse.h>

#include "phrod/integrators/sundials_context.hpp"

namespace phrod {
namespace {

// A = [[2, -1, 0], [-1, 2, -1], [0, -1, 2]], b = A (1, 2, 3) = (0, 0, 4).
constexpr double kRhs[3] = {0.0, 0.0, 4.0};

TEST(SundialsLink, BandSolverSolvesTridiagonalSystem) {
  SundialsContext context;
  SUNMatrix A = SUNBandMatrix(3, 1, 1, context);
  N_Vector x = N_VNew_Serial(3, context);
  N_Vector b = N_VNew_Serial(3, context);
  for (sunindextype i = 0; i < 3; ++i) {
    SM_ELEMENT_B(A, i, i) = 2.0;
    if (i > 0) SM_ELEMENT_B(A, i, i - 1) = -1.0;
    if (i < 2) SM_ELEMENT_B(A, i, i + 1) = -1.0;
    NV_Ith_S(b, i) = kRhs[i];
  }
  SUNLinearSolver solver = SUNLinSol_Band(x, A, context);
  ASSERT_NE(solver, nullptr);
  EXPECT_EQ(SUNLinSolSetup(solver, A), 0);
  EXPECT_EQ(SUNLinSolSolve(solver, A, x, b, 0.0), 0);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(NV_Ith_S(x, i), i + 1.0, 1e-14);
  SUNLinSolFree(solver);
  N_VDestroy(b);
  N_VDestroy(x);
  SUNMatDestroy(A);
}

TEST(SundialsLink, KluSolverSolvesTridiagonalSystem) {
  SundialsContext context;
  SUNMatrix A = SUNSparseMatrix(3, 3, 7, CSC_MAT, context);
  sunindextype* column_pointers = SUNSparseMatrix_IndexPointers(A);
  sunindextype* row_indices = SUNSparseMatrix_IndexValues(A);
  double* values = SUNSparseMatrix_Data(A);
  const sunindextype pointers[4] = {0, 2, 5, 7};
  const sunindextype rows[7] = {0, 1, 0, 1, 2, 1, 2};
  const double data[7] = {2, -1, -1, 2, -1, -1, 2};
  for (int i = 0; i < 4; ++i) column_pointers[i] = pointers[i];
  for (int i = 0; i < 7; ++i) {
    row_indices[i] = rows[i];
    values[i] = data[i];
  }
  N_Vector x = N_VNew_Serial(3, context);
  N_Vector b = N_VNew_Serial(3, context);
  for (int i = 0; i < 3; ++i) NV_Ith_S(b, i) = kRhs[i];
  SUNLinearSolver solver = SUNLinSol_KLU(x, A, context);
  ASSERT_NE(solver, nullptr);
  EXPECT_EQ(SUNLinSolSetup(solver, A), 0);
  EXPECT_EQ(SUNLinSolSolve(solver, A, x, b, 0.0), 0);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(NV_Ith_S(x, i), i + 1.0, 1e-14);
  SUNLinSolFree(solver);
  N_VDestroy(b);
  N_VDestroy(x);
  SUNMatDestroy(A);
}

TEST(SundialsLink, CvodeAndIdaCreate) {
  SundialsContext context;
  void* cvode = CVodeCreate(CV_BDF, context);
  ASSERT_NE(cvode, nullptr);
  CVodeFree(&cvode);
  void* ida = IDACreate(context);
  ASSERT_NE(ida, nullptr);
  IDAFree(&ida);
  EXPECT_FALSE(sundials_version().empty());
}

TEST(SundialsLink, FlagCheckNamesTheFunction) {
  try {
    check_sundials_flag(-3, "CVode");
    FAIL() << "expected a throw";
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find("CVode failed with flag -3"), std::string::npos);
  }
  EXPECT_NO_THROW(check_sundials_flag(0, "CVode"));
}

}  // namespace
}  // namespace phrod
