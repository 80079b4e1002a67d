#include "kerb/agents/adam.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace kerb::agents {
namespace {

using Eigen::VectorXd;

TEST(Adam, FirstStepMatchesHandComputation) {
  // Step 1: m = (1 - b1) g, v = (1 - b2) g^2, so m_hat = g, v_hat = g^2 and
  // theta_1 = theta_0 - lr g / (|g| + eps); a zero gradient entry leaves its parameter alone.
  AdamConfig config;
  config.learning_rate = 0.01;
  Adam adam(3, config);
  VectorXd params(3), grad(3);
  params << 1.0, -2.0, 0.5;
  grad << 2.0, -0.5, 0.0;
  ASSERT_TRUE(adam.step(params, grad));
  EXPECT_EQ(adam.step_count(), 1);
  EXPECT_NEAR(adam.first_moment()(0), 0.2, 1e-16);
  EXPECT_NEAR(adam.second_moment()(0), 0.004, 1e-16);
  EXPECT_NEAR(params(0), 1.0 - 0.01 * 2.0 / (2.0 + 1e-8), 1e-15);
  EXPECT_NEAR(params(1), -2.0 + 0.01 * 0.5 / (0.5 + 1e-8), 1e-15);
  EXPECT_EQ(params(2), 0.5);
}

TEST(Adam, SecondStepMatchesHandComputation) {
  // g1 = 1, g2 = 3 on one parameter: m2 = 0.9 * 0.1 + 0.1 * 3 = 0.39, v2 = 0.999 * 0.001 + 0.001 * 9 =
  // 0.009999, m_hat = 0.39 / 0.19, v_hat = 0.009999 / 0.001999.
  Adam adam(1, AdamConfig{});
  VectorXd p = VectorXd::Zero(1);
  adam.step(p, VectorXd::Constant(1, 1.0));
  const double after_first = p(0);
  adam.step(p, VectorXd::Constant(1, 3.0));
  const double m_hat = 0.39 / (1.0 - 0.81), v_hat = 0.009999 / (1.0 - 0.999 * 0.999);
  EXPECT_NEAR(p(0), after_first - 1e-3 * m_hat / (std::sqrt(v_hat) + 1e-8), 1e-15);
}

TEST(Adam, ConvergesOnAnIllConditionedQuadratic) {
  // f = 0.5 sum a_i (theta_i - c_i)^2 with curvatures 1 to 100.
  VectorXd a(3), c(3);
  a << 1.0, 10.0, 100.0;
  c << 1.0, -2.0, 3.0;
  AdamConfig config;
  config.learning_rate = 0.01;
  Adam adam(3, config);
  VectorXd theta = VectorXd::Zero(3);
  for (int i = 0; i < 5000; ++i) adam.step(theta, a.cwiseProduct(theta - c));
  EXPECT_LT((theta - c).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(Adam, ClipScalesTheGradientDownToTheMaximumNorm) {
  AdamConfig config;
  config.max_grad_norm = 1.0;
  Adam adam(2, config);
  VectorXd p = VectorXd::Zero(2), g(2);
  g << 3.0, 4.0;  // norm 5: used as (0.6, 0.8)
  adam.step(p, g);
  EXPECT_NEAR(adam.first_moment()(0), 0.1 * 0.6, 1e-16);
  EXPECT_NEAR(adam.first_moment()(1), 0.1 * 0.8, 1e-16);
  EXPECT_NEAR(adam.second_moment()(1), 0.001 * 0.64, 1e-16);
  EXPECT_DOUBLE_EQ(adam.last_grad_norm(), 5.0);
}

TEST(Adam, RejectsANonFiniteGradientAndChangesNothing) {
  Adam adam(2, AdamConfig{});
  VectorXd p(2), g(2);
  p << 1.0, 2.0;
  g << 1.0, std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(adam.step(p, g));
  EXPECT_EQ(p(0), 1.0);
  EXPECT_EQ(p(1), 2.0);
  EXPECT_EQ(adam.step_count(), 0);
  EXPECT_EQ(adam.first_moment().cwiseAbs().maxCoeff(), 0.0);
}

TEST(Adam, RejectsSettingsOutOfRange) {
  AdamConfig bad;
  bad.learning_rate = 0.0;
  EXPECT_THROW(Adam(2, bad), std::invalid_argument);
  bad = AdamConfig{};
  bad.beta2 = 1.0;
  EXPECT_THROW(Adam(2, bad), std::invalid_argument);
  bad = AdamConfig{};
  bad.max_grad_norm = -1.0;
  EXPECT_THROW(Adam(2, bad), std::invalid_argument);
  Adam adam(2, AdamConfig{});
  VectorXd p = VectorXd::Zero(3);
  EXPECT_THROW(adam.step(p, VectorXd::Zero(3)), std::invalid_argument);
}

}  // namespace
}  // namespace kerb::agents
