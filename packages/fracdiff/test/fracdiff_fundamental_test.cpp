// Tests of the fundamental solution: Phi against the mpmath reference, the three evaluation
// methods against each other, closed forms (alpha = 1, 2), an independent Bessel/cosine
// quadrature, R_alpha, ball masses and box integrals (paper's I5 values).
#include "FracH2_FundamentalSolution.hpp"
#include "fracdiff_test_utils.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using frach2::Phi;
using frach2::PhiMethod;
using frach2::PhiWithMethod;
using fracdiff_test::readReferenceCsv;

TEST(Phi, MatchesMpmathReference2D) {
  const auto rows = readReferenceCsv("fundamental_Phi2_reference.csv");  // alpha, r, Phi2
  ASSERT_GE(rows.size(), 75u);
  double worst = 0;
  for (const auto& row : rows) {
    const double alpha = row[0], r = row[1], ref = row[2];
    const double v = Phi(2, alpha, r);
    const double err = std::fabs(v - ref);
    EXPECT_LE(err, std::max(1e-13 * std::fabs(ref), 1e-17)) << "alpha " << alpha << " r " << r;
    worst = std::max(worst, err / std::fabs(ref));
  }
  std::printf("max relative error of Phi_2 vs fundamental_Phi2_reference.csv: %.2e\n", worst);
}

/// The Mellin-Barnes integral against each series where the series is declared usable, and the
/// automatic choice equal to the Mellin-Barnes integral everywhere in between.
TEST(Phi, MethodsAgree) {
  for (int d = 1; d <= 3; ++d)
    for (double alpha : {1.01, 1.1, 1.5, 1.9, 1.95}) {
      int nPower = 0, nAsym = 0;
      for (double r = 0.01; r < 60; r *= 1.03) {
        const auto mb = PhiWithMethod(d, alpha, r, PhiMethod::MellinBarnes);
        ASSERT_TRUE(mb.usable);
        const auto ps = PhiWithMethod(d, alpha, r, PhiMethod::PowerSeries);
        const auto as = PhiWithMethod(d, alpha, r, PhiMethod::Asymptotic);
        // (The Mellin-Barnes sum scales like (r^2/4)^c, c < 0: for r < 0.3 it cancels too much to
        // be a reference, and it is not used there.)
        if (ps.usable && r > 0.3 && r < 30) {
          ++nPower;
          EXPECT_NEAR(ps.value, mb.value, 1e-14 * std::fabs(ps.value)) << "power, d " << d << " alpha " << alpha << " r " << r;
        }
        if (as.usable && r < 30) {
          ++nAsym;
          EXPECT_NEAR(as.value, mb.value, 1e-14 * std::fabs(as.value)) << "asym, d " << d << " alpha " << alpha << " r " << r;
        }
        EXPECT_TRUE(ps.usable || as.usable || std::fabs(Phi(d, alpha, r) - mb.value) == 0)
            << "the gap between the series is the Mellin-Barnes integral";
        EXPECT_GT(Phi(d, alpha, r), 0);
      }
      EXPECT_GT(nPower, 10) << "d " << d << " alpha " << alpha;
      EXPECT_GT(nAsym, 10) << "d " << d << " alpha " << alpha;
    }
}

TEST(Phi, ClosedFormsAtAlphaOneAndTwo) {
  for (int d = 1; d <= 3; ++d)
    for (double r = 0; r < 12; r += 0.25) {
      // alpha = 2: (4 pi)^(-d/2) exp(-r^2/4); alpha = 1: Cauchy.
      const double gauss = std::pow(4 * M_PI, -0.5 * d) * std::exp(-r * r / 4);
      const double cauchy = std::tgamma(0.5 * (d + 1)) / std::pow(M_PI, 0.5 * (d + 1)) * std::pow(1 + r * r, -0.5 * (d + 1));
      EXPECT_NEAR(Phi(d, 2.0, r), gauss, 1e-15 * gauss);
      EXPECT_NEAR(Phi(d, 1.0, r), cauchy, 1e-15 * cauchy);
      // The general Mellin-Barnes machinery reproduces both.
      EXPECT_NEAR(PhiWithMethod(d, 2.0, r, PhiMethod::MellinBarnes).value, gauss, 1e-14 * gauss + 1e-18);
      EXPECT_NEAR(PhiWithMethod(d, 1.0, r, PhiMethod::MellinBarnes).value, cauchy, 1e-14 * cauchy);
    }
  // Near the limits the general method joins the closed forms continuously.
  EXPECT_NEAR(Phi(2, 1.999999, 1.0), Phi(2, 2.0, 1.0), 1e-5);
  EXPECT_NEAR(Phi(2, 1.000001, 1.0), Phi(2, 1.0, 1.0), 1e-5);
}

/// Composite Gauss-Legendre rule on [a, b] with `panels` panels of 20 points.
double integrate(const std::function<double(double)>& f, double a, double b, int panels) {
  static const double x20[10] = {0.0765265211334973, 0.2277858511416451, 0.3737060887154195, 0.5108670019508271,
                                 0.6360536807265150, 0.7463319064601508, 0.8391169718222188, 0.9122344282513259,
                                 0.9639719272779138, 0.9931285991850949};
  static const double w20[10] = {0.1527533871307258, 0.1491729864726037, 0.1420961093183820, 0.1316886384491766,
                                 0.1181945319615184, 0.1019301198172404, 0.0832767415767048, 0.0626720483341091,
                                 0.0406014298003869, 0.0176140071391521};
  double sum = 0;
  const double h = (b - a) / panels;
  for (int p = 0; p < panels; ++p) {
    const double c = a + (p + 0.5) * h, hh = 0.5 * h;
    for (int i = 0; i < 10; ++i) sum += w20[i] * hh * (f(c - hh * x20[i]) + f(c + hh * x20[i]));
  }
  return sum;
}

TEST(Phi, IndependentQuadratureOfTheDefinition) {
  // Direct quadrature of (A.3) with std::cyl_bessel_j and of Phi_1 = (1/pi) int cos(rw) e^(-w^alpha) dw.
  // w = u^10 makes e^(-w^alpha) smooth at 0 for alpha = 1.1, 1.5, 1.9 (10 alpha is an integer).
  // Limited by the oscillation and by cyl_bessel_j to ~1e-11 of Phi(0).
  for (double alpha : {1.1, 1.5, 1.9}) {
    const double U = std::pow(std::pow(45.0, 1 / alpha), 0.1);  // e^(-w^alpha) < 3e-20 beyond
    for (double r : {0.0, 0.3, 1.0, 2.0, 3.5, 5.0}) {
      const auto f2 = [&](double u) {
        const double w = std::pow(u, 10);
        return 10 * std::pow(u, 9) * w * std::exp(-std::pow(w, alpha)) * std::cyl_bessel_j(0.0, r * w);
      };
      const auto f1 = [&](double u) {
        const double w = std::pow(u, 10);
        return 10 * std::pow(u, 9) * std::cos(r * w) * std::exp(-std::pow(w, alpha));
      };
      const double q2 = integrate(f2, 0, U, 400) / (2 * M_PI), q1 = integrate(f1, 0, U, 400) / M_PI;
      EXPECT_NEAR(Phi(2, alpha, r), q2, 1e-11 * Phi(2, alpha, 0)) << "alpha " << alpha << " r " << r;
      EXPECT_NEAR(Phi(1, alpha, r), q1, 1e-11 * Phi(1, alpha, 0)) << "alpha " << alpha << " r " << r;
    }
  }
}

TEST(Phi, LargeArgumentsAreRobust) {
  // Case 1 evaluates Phi at |x| / t^(1/alpha) up to ~80; the tail is ~ r^-(d+alpha).
  for (int d = 1; d <= 3; ++d)
    for (double alpha : {1.1, 1.5, 1.9}) {
      double prev = Phi(d, alpha, 0);
      for (double r = 0.5; r <= 1000; r *= 1.1) {
        const double v = Phi(d, alpha, r);
        ASSERT_TRUE(std::isfinite(v));
        EXPECT_GT(v, 0);
        EXPECT_LT(v, prev) << "Phi decreases: d " << d << " alpha " << alpha << " r " << r;
        prev = v;
      }
      const double slope = std::log(Phi(d, alpha, 200) / Phi(d, alpha, 2000)) / std::log(10.0);
      EXPECT_NEAR(slope, d + alpha, 1e-3);
      EXPECT_EQ(Phi(d, alpha, INFINITY), 0.0);
    }
}

TEST(Phi, FundamentalSolutionScaling) {
  for (int d = 1; d <= 2; ++d)
    for (double alpha : {1.1, 1.5, 1.9})
      for (double t : {0.5, 1.0, 1.5})
        for (double x : {0.0, 0.7, 3.0, 40.0}) {
          const double tau = std::pow(t, 1 / alpha);
          EXPECT_NEAR(frach2::fundamentalSolution(d, alpha, x, t), std::pow(tau, -d) * Phi(d, alpha, x / tau),
                      1e-15 * frach2::fundamentalSolution(d, alpha, x, t));
        }
  EXPECT_EQ(frach2::fundamentalSolution(2, 1.5, 1.0, 1.0), Phi(2, 1.5, 1.0));
}

TEST(Phi, BallMassIsTheIntegralOfPhi) {
  // d/dR mass(R) = omega_d R^(d-1) Phi(R), and mass -> 1.
  for (int d = 1; d <= 3; ++d) {
    const double omega = 2 * std::pow(M_PI, 0.5 * d) / std::tgamma(0.5 * d);
    for (double alpha : {1.1, 1.5, 1.9}) {
      for (double R : {0.2, 0.9, 2.0, 4.5, 9.0, 15.0, 30.0}) {
        const double h = 1e-3 * R;
        const double deriv = (8 * (frach2::PhiBallMass(d, alpha, R + h) - frach2::PhiBallMass(d, alpha, R - h)) -
                              (frach2::PhiBallMass(d, alpha, R + 2 * h) - frach2::PhiBallMass(d, alpha, R - 2 * h))) /
                             (12 * h);
        const double expect = omega * std::pow(R, d - 1) * Phi(d, alpha, R);
        EXPECT_NEAR(deriv, expect, 1e-8 * expect) << "d " << d << " alpha " << alpha << " R " << R;
      }
      EXPECT_NEAR(frach2::PhiBallMass(d, alpha, 1e8), 1.0, 1e-8);
      EXPECT_EQ(frach2::PhiBallMass(d, alpha, 0.0), 0.0);
    }
  }
}

TEST(Phi, RAlphaMatchesReference) {
  const auto rows = readReferenceCsv("R_alpha.csv");
  ASSERT_EQ(rows.size(), 3u);
  for (const auto& row : rows) EXPECT_NEAR(frach2::R_alpha(row[0]), row[1], 1e-15 * row[1]) << "alpha " << row[0];
  // The paper's rounded values.
  EXPECT_NEAR(frach2::R_alpha(1.1), 6.688, 5e-4);
  EXPECT_NEAR(frach2::R_alpha(1.5), 1.705, 5e-4);
  EXPECT_NEAR(frach2::R_alpha(1.9), 1.19, 5e-3);
  EXPECT_THROW(frach2::R_alpha(1.0), std::invalid_argument);
}

TEST(BoxIntegral, MatchesPaperReferenceI5) {
  // case1_dense_reference.csv: I5_exact for t = 1.5, a = 5, d = 2.
  const double expect[3][2] = {{1.1, 0.776149624556336}, {1.5, 0.89436902668626}, {1.9, 0.976129003264287}};
  for (const auto& e : expect) {
    const double v = frach2::fundamentalSolutionBoxIntegral(2, e[0], 1.5, 5.0);
    EXPECT_NEAR(v, e[1], 1e-13) << "alpha " << e[0];
    std::printf("I5(alpha = %.1f) = %.15f (reference %.15f)\n", e[0], v, e[1]);
  }
  const auto rows = readReferenceCsv("case1_dense_reference.csv");  // alpha,Nx,Dom,h,sigma,I5_exact,...
  for (const auto& row : rows) EXPECT_NEAR(frach2::fundamentalSolutionBoxIntegral(2, row[0], 1.5, 5.0), row[5], 1e-13);
}

TEST(BoxIntegral, ClosedFormsAndLimits) {
  for (double A : {0.3, 1.0, 2.5, 7.0}) {
    // alpha = 2 factorises: erf(A/2)^d.  The face quadrature is the general code path.
    for (int d = 1; d <= 3; ++d)
      EXPECT_NEAR(frach2::fundamentalSolutionBoxIntegral(d, 2.0, 1.0, A), std::pow(std::erf(A / 2), d), 1e-14);
    // alpha = 1, d = 2: (2/pi) atan(A^2 / sqrt(1 + 2 A^2)).
    EXPECT_NEAR(frach2::fundamentalSolutionBoxIntegral(2, 1.0, 1.0, A),
                2 / M_PI * std::atan(A * A / std::sqrt(1 + 2 * A * A)), 1e-14);
  }
  for (double alpha : {1.1, 1.5, 1.9}) {
    // d = 1 is the mass of [-A, A]; huge boxes hold everything; t scales the box.
    EXPECT_DOUBLE_EQ(frach2::fundamentalSolutionBoxIntegral(1, alpha, 1.0, 2.0), frach2::PhiBallMass(1, alpha, 2.0));
    for (int d = 1; d <= 3; ++d) {
      EXPECT_NEAR(frach2::fundamentalSolutionBoxIntegral(d, alpha, 1.0, 1e9), 1.0, 1e-9);
      EXPECT_NEAR(frach2::fundamentalSolutionBoxIntegral(d, alpha, 2.0, 3.0),
                  frach2::fundamentalSolutionBoxIntegral(d, alpha, 1.0, 3.0 / std::pow(2.0, 1 / alpha)), 1e-14);
      // The box lies between its inscribed and circumscribed balls.
      const double box = frach2::fundamentalSolutionBoxIntegral(d, alpha, 1.0, 2.0);
      EXPECT_GE(box, frach2::PhiBallMass(d, alpha, 2.0) - 1e-15);
      EXPECT_LE(box, frach2::PhiBallMass(d, alpha, 2.0 * std::sqrt(double(d))) + 1e-15);
    }
  }
}

TEST(FundamentalSolution, RejectsBadArguments) {
  const auto message = [](auto&& f) {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_NE(message([] { Phi(4, 1.5, 1.0); }).find("d = 4 is not 1, 2 or 3"), std::string::npos);
  EXPECT_NE(message([] { Phi(2, 2.5, 1.0); }).find("alpha = 2.5 is outside [1, 2]"), std::string::npos);
  EXPECT_NE(message([] { Phi(2, 0.5, 1.0); }).find("alpha = 0.5"), std::string::npos);
  EXPECT_NE(message([] { Phi(2, 1.5, -1.0); }).find("r = -1 must be >= 0"), std::string::npos);
  EXPECT_NE(message([] { Phi(2, 1.5, NAN); }).find("r = nan"), std::string::npos);
  EXPECT_NE(message([] { frach2::fundamentalSolution(2, 1.5, 1.0, 0.0); }).find("t = 0 must be positive"),
            std::string::npos);
  EXPECT_NE(message([] { frach2::fundamentalSolutionBoxIntegral(2, 1.5, 1.0, -2.0); }).find("halfwidth = -2"),
            std::string::npos);
}

}  // namespace
