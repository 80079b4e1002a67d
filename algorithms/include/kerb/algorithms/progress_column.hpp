// The names of progress.csv's columns (kerb train's log of epochs), apart from the trainer so that
// readers of the file (kerb compare) include only the names.
#pragma once

#include <string>

namespace kerb::algorithms {

/// progress.csv's column names: progress_columns() writes them and every reader (kerb compare's
/// summaries) takes them from here, so that a renamed column is one edit and a misspelt one does not
/// compile.
namespace progress_column {
inline constexpr const char* epoch = "epoch";                          ///< 1-based epoch
inline constexpr const char* env_steps = "env_steps";                  ///< env steps so far, all learners
inline constexpr const char* episodes = "episodes";                    ///< finished episodes in the epoch
inline constexpr const char* mean_return = "mean_return";              ///< EpochStats::mean_return
inline constexpr const char* risk_estimate = "risk_estimate";          ///< J_risk, EpochStats::risk_estimate
inline constexpr const char* violations = "violations";                ///< EpochStats::violations
inline constexpr const char* risk_per_episode = "risk_per_episode";    ///< EpochStats::risk_per_episode
inline constexpr const char* successes = "successes";                  ///< EpochStats::successes
inline constexpr const char* eval_return = "eval_return";              ///< EpochStats::eval_return
inline constexpr const char* eval_risk_estimate = "eval_risk_estimate";  ///< EpochStats::eval_risk_estimate
inline constexpr const char* eval_violations = "eval_violations";      ///< EpochStats::eval_violations
inline constexpr const char* eval_return_se = "eval_return_se";        ///< EpochStats::eval_return_se
inline constexpr const char* eval_success_rate = "eval_success_rate";  ///< EpochStats::eval_success_rate
inline constexpr const char* kl = "kl";                                ///< EpochStats::kl
inline constexpr const char* entropy = "entropy";                      ///< EpochStats::entropy, nats
inline constexpr const char* value_loss = "value_loss";                ///< EpochStats::value_loss
inline constexpr const char* risk_loss = "risk_loss";                  ///< EpochStats::risk_loss
inline constexpr const char* seconds = "seconds";                      ///< wall time of the epoch, s
inline constexpr const char* steps_per_s = "steps_per_s";              ///< EpochStats::steps_per_second
/// Prefix of a further constraint's J_risk column, risk_estimate_<risk name>.
inline constexpr const char* further_risk_estimate_prefix = "risk_estimate_";
/// The evaluation's mean of a task metric: "eval_<metric>".
std::string eval_metric(const std::string& metric);
/// A further constraint's J_risk: "risk_estimate_<risk>".
std::string further_risk_estimate(const std::string& risk);
/// A further constraint's J_risk in the evaluation episodes: "eval_risk_estimate_<risk>".
std::string further_eval_risk_estimate(const std::string& risk);
}  // namespace progress_column

}  // namespace kerb::algorithms
