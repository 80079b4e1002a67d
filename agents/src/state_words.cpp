// Named state words (see state_words.hpp).
#include "kerb/agents/state_words.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>

namespace kerb::agents {
namespace {

[[noreturn]] void fail(const std::string& name, const std::string& why) {
  throw std::invalid_argument("training state entry '" + name + "': " + why);
}

}  // namespace

void StateWriter::words(std::string name, std::vector<std::uint64_t> words) {
  out_.emplace_back(std::move(name), std::move(words));
}

void StateWriter::reals(std::string name, const Eigen::Ref<const Eigen::VectorXd>& values) {
  std::vector<std::uint64_t> w(static_cast<std::size_t>(values.size()));
  for (Eigen::Index i = 0; i < values.size(); ++i) w[static_cast<std::size_t>(i)] = std::bit_cast<std::uint64_t>(values(i));
  words(std::move(name), std::move(w));
}

void StateWriter::integers(std::string name, const std::vector<std::int64_t>& values) {
  std::vector<std::uint64_t> w;
  w.reserve(values.size());
  for (const std::int64_t v : values) w.push_back(static_cast<std::uint64_t>(v));
  words(std::move(name), std::move(w));
}

void StateWriter::stream(std::string name, const sim::Rng& rng) {
  const sim::Rng::Words w = rng.words();
  words(std::move(name), std::vector<std::uint64_t>(w.begin(), w.end()));
}

void StateWriter::adam(const std::string& name, const Adam& adam) {
  integers(name + ".step_count", {adam.step_count()});
  reals(name + ".first_moment", adam.first_moment());
  reals(name + ".second_moment", adam.second_moment());
}

StateReader::StateReader(const NamedWords& in) : in_(in) {
  std::set<std::string> names;
  for (const auto& [name, words] : in_)
    if (!names.insert(name).second) fail(name, "given twice");
}

const std::vector<std::uint64_t>& StateReader::words(const std::string& name, std::int64_t count) {
  const auto it = std::find_if(in_.begin(), in_.end(), [&](const auto& e) { return e.first == name; });
  if (it == in_.end()) fail(name, "missing");
  if (count >= 0 && it->second.size() != static_cast<std::size_t>(count))
    fail(name, std::to_string(it->second.size()) + " words, expected " + std::to_string(count));
  read_.insert(name);
  return it->second;
}

Eigen::VectorXd StateReader::reals(const std::string& name, std::int64_t count) {
  const std::vector<std::uint64_t>& w = words(name, count);
  Eigen::VectorXd v(static_cast<Eigen::Index>(w.size()));
  for (std::size_t i = 0; i < w.size(); ++i) {
    v(static_cast<Eigen::Index>(i)) = std::bit_cast<double>(w[i]);
    if (!std::isfinite(v(static_cast<Eigen::Index>(i)))) fail(name, "non-finite value at index " + std::to_string(i));
  }
  return v;
}

std::vector<std::int64_t> StateReader::integers(const std::string& name, std::int64_t count) {
  const std::vector<std::uint64_t>& w = words(name, count);
  std::vector<std::int64_t> out;
  out.reserve(w.size());
  for (const std::uint64_t x : w) out.push_back(static_cast<std::int64_t>(x));
  return out;
}

void StateReader::stream(const std::string& name, sim::Rng& rng) {
  const std::vector<std::uint64_t>& w = words(name, 6);
  try {
    rng.set_words({w[0], w[1], w[2], w[3], w[4], w[5]});
  } catch (const std::invalid_argument& e) {
    fail(name, e.what());
  }
}

void StateReader::adam(const std::string& name, Adam& adam) {
  const std::int64_t steps = integers(name + ".step_count", 1)[0];
  const Eigen::VectorXd m = reals(name + ".first_moment", adam.size());
  const Eigen::VectorXd v = reals(name + ".second_moment", adam.size());
  try {
    adam.restore(steps, m, v);
  } catch (const std::invalid_argument& e) {
    fail(name, e.what());
  }
}

NamedWords StateReader::take_prefix(const std::string& prefix) {
  NamedWords out;
  for (const auto& [name, words] : in_) {
    if (!name.starts_with(prefix)) continue;
    out.emplace_back(name.substr(prefix.size()), words);
    read_.insert(name);
  }
  return out;
}

void StateReader::expect_all_read() const {
  for (const auto& [name, words] : in_)
    if (!read_.contains(name)) fail(name, "unknown (a state of another run or build)");
}

}  // namespace kerb::agents
