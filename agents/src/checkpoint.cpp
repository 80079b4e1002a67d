// Binary checkpoints (format in checkpoint.hpp).
#include "kerb/agents/checkpoint.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string_view>
#include <system_error>

namespace kerb::agents {
namespace {

using Bytes = std::vector<unsigned char>;

constexpr std::string_view kMagic = "KERBCKPT";
constexpr std::uint64_t kMaxWidth = 1u << 20;   // widest layer or vector a checkpoint may declare
constexpr std::uint64_t kMaxLayers = 64;        // most hidden layers a network may declare
constexpr std::uint64_t kMaxCritics = 64;       // most critics a checkpoint may hold
constexpr std::uint64_t kMaxNameLength = 4096;  // longest critic or state name
constexpr std::uint64_t kMaxStateEntries = 64;  // most algorithm state entries
constexpr std::uint64_t kMaxTrainingEntries = 1u << 16;  // most training state entries (a few per learner)
constexpr std::uint64_t kMaxTrainingWords = std::uint64_t{1} << 32;  // most words of one entry

// FNV-1a, 64-bit (Fowler, Noll, Vo).
std::uint64_t fnv1a(const unsigned char* data, std::size_t size) {
  std::uint64_t hash = 0xcbf29ce484222325ULL;
  for (std::size_t i = 0; i < size; ++i) {
    hash ^= data[i];
    hash *= 0x100000001b3ULL;
  }
  return hash;
}

std::string where(const std::filesystem::path& path) {
  return "checkpoint '" + path.string() + "': ";
}

// ---------------------------------------------------------------------------------------------
// Writing.

class Writer {
 public:
  void u8(std::uint8_t x) { bytes_.push_back(x); }
  void u32(std::uint32_t x) {
    for (int i = 0; i < 4; ++i) bytes_.push_back(static_cast<unsigned char>(x >> (8 * i)));
  }
  void u64(std::uint64_t x) {
    for (int i = 0; i < 8; ++i) bytes_.push_back(static_cast<unsigned char>(x >> (8 * i)));
  }
  void size(Eigen::Index n) { u64(static_cast<std::uint64_t>(n)); }
  void f64(double x) { u64(std::bit_cast<std::uint64_t>(x)); }
  void f64s(const Eigen::VectorXd& v) {
    for (const double x : v) f64(x);
  }
  void text(std::string_view s) {
    u64(s.size());
    bytes_.insert(bytes_.end(), s.begin(), s.end());
  }
  void sizes(const std::vector<Eigen::Index>& v) {
    u64(v.size());
    for (const Eigen::Index n : v) size(n);
  }
  Bytes& bytes() { return bytes_; }

 private:
  Bytes bytes_;
};

// Refuses to write what load_checkpoint() would reject.
void require_finite(const std::filesystem::path& path, const Eigen::VectorXd& v, const std::string& field) {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v(i))) {
      throw std::runtime_error(where(path) + "refusing to save non-finite value " + std::to_string(v(i)) +
                               " in " + field + "[" + std::to_string(i) + "]");
    }
  }
}

Bytes serialize(const std::filesystem::path& path, const Checkpoint& c) {
  const GaussianPolicy& policy = c.policy;
  require_finite(path, policy.params(), "policy.params");
  if (c.normalizer) {
    require_finite(path, c.normalizer->mean(), "normalizer.mean");
    require_finite(path, c.normalizer->m2(), "normalizer.m2");
  }
  if (c.critics.size() > kMaxCritics) throw std::runtime_error(where(path) + "more than 64 critics");
  for (const NamedCritic& nc : c.critics) {
    if (nc.name.size() > kMaxNameLength)
      throw std::runtime_error(where(path) + "critic name longer than 4096 bytes");
    require_finite(path, nc.critic.params(), "critic '" + nc.name + "'.params");
  }
  if (c.algorithm_state.size() > kMaxStateEntries)
    throw std::runtime_error(where(path) + "more than 64 algorithm state entries");
  for (const auto& [name, values] : c.algorithm_state) {
    if (name.size() > kMaxNameLength)
      throw std::runtime_error(where(path) + "algorithm state name longer than 4096 bytes");
    if (values.size() > kMaxWidth)
      throw std::runtime_error(where(path) + "algorithm state '" + name + "' longer than 2^20 values");
    require_finite(path, Eigen::Map<const Eigen::VectorXd>(values.data(), static_cast<Eigen::Index>(values.size())),
                   "algorithm state '" + name + "'");
  }
  if (c.training_state.size() > kMaxTrainingEntries)
    throw std::runtime_error(where(path) + "more than 65536 training state entries");
  for (const auto& [name, words] : c.training_state)
    if (name.size() > kMaxNameLength)
      throw std::runtime_error(where(path) + "training state name longer than 4096 bytes");

  Writer w;
  w.bytes().insert(w.bytes().end(), kMagic.begin(), kMagic.end());
  w.u32(kCheckpointFormatVersion);
  w.size(policy.observation_dim());
  w.size(policy.action_dim());
  w.sizes(policy.config().hidden);
  w.f64(policy.config().init_std);
  w.f64(policy.config().std_floor);
  w.f64(policy.config().output_scale);
  w.f64s(policy.action_low());
  w.f64s(policy.action_high());
  w.size(policy.param_count());
  w.f64s(policy.params());
  w.u8(c.normalizer ? 1 : 0);
  if (c.normalizer) {
    const RunningNormalizer& n = *c.normalizer;
    w.size(n.dim());
    w.f64(n.config().clip);
    w.f64(n.config().epsilon);
    w.u8(n.frozen() ? 1 : 0);
    w.u64(n.count());
    w.f64s(n.mean());
    w.f64s(n.m2());
  }
  w.u64(c.critics.size());
  for (const NamedCritic& nc : c.critics) {
    w.text(nc.name);
    w.size(nc.critic.state_dim());
    w.sizes(nc.critic.config().hidden);
    w.f64(nc.critic.config().output_scale);
    w.size(nc.critic.param_count());
    w.f64s(nc.critic.params());
  }
  w.u64(c.algorithm_state.size());
  for (const auto& [name, values] : c.algorithm_state) {
    w.text(name);
    w.u64(values.size());
    for (const double v : values) w.f64(v);
  }
  w.u64(c.training_state.size());
  for (const auto& [name, words] : c.training_state) {
    w.text(name);
    w.u64(words.size());
    for (const std::uint64_t x : words) w.u64(x);
  }
  w.u64(fnv1a(w.bytes().data(), w.bytes().size()));
  return std::move(w.bytes());
}

// Writes all of bytes to a new file and forces it to disk.
void write_file_synced(const std::filesystem::path& file, const Bytes& bytes) {
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0)
    throw std::system_error(errno, std::generic_category(), "cannot create '" + file.string() + "'");
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const int err = errno;
      ::close(fd);
      throw std::system_error(err, std::generic_category(), "cannot write '" + file.string() + "'");
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    throw std::system_error(err, std::generic_category(), "cannot flush '" + file.string() + "'");
  }
  if (::close(fd) != 0)
    throw std::system_error(errno, std::generic_category(), "cannot close '" + file.string() + "'");
}

// ---------------------------------------------------------------------------------------------
// Reading: a cursor over the file's bytes that names the field it fails on.

class Reader {
 public:
  Reader(const std::filesystem::path& path, const Bytes& bytes) : path_(path), bytes_(bytes) {}

  [[noreturn]] void fail(const std::string& why) const { throw std::runtime_error(where(path_) + why); }

  std::size_t offset() const { return pos_; }
  std::size_t remaining() const { return bytes_.size() - pos_; }

  // Fails with "truncated" unless `count` more bytes of `field` are there.
  void need(std::size_t count, const std::string& field) const {
    if (count > remaining()) {
      fail("truncated file: " + field + " needs " + std::to_string(count) + " bytes at offset " +
           std::to_string(pos_) + ", the file has " + std::to_string(bytes_.size()) + " bytes");
    }
  }
  std::uint8_t u8(const std::string& field) {
    need(1, field);
    return bytes_[pos_++];
  }
  std::uint32_t u32(const std::string& field) {
    need(4, field);
    std::uint32_t x = 0;
    for (int i = 0; i < 4; ++i) x |= static_cast<std::uint32_t>(bytes_[pos_++]) << (8 * i);
    return x;
  }
  std::uint64_t u64(const std::string& field) {
    need(8, field);
    std::uint64_t x = 0;
    for (int i = 0; i < 8; ++i) x |= static_cast<std::uint64_t>(bytes_[pos_++]) << (8 * i);
    return x;
  }
  bool flag(const std::string& field) {
    const std::uint8_t x = u8(field);
    if (x > 1) fail(field + " must be 0 or 1, got " + std::to_string(x));
    return x == 1;
  }
  // A size in [lo, hi].
  Eigen::Index size(const std::string& field, std::uint64_t lo, std::uint64_t hi) {
    const std::uint64_t n = u64(field);
    if (n < lo || n > hi) {
      fail("size out of range: " + field + " = " + std::to_string(n) + " (must be in [" + std::to_string(lo) +
           ", " + std::to_string(hi) + "])");
    }
    return static_cast<Eigen::Index>(n);
  }
  std::vector<Eigen::Index> widths(const std::string& field) {
    const Eigen::Index count = size(field + " count", 0, kMaxLayers);
    std::vector<Eigen::Index> v;
    for (Eigen::Index i = 0; i < count; ++i)
      v.push_back(size(field + "[" + std::to_string(i) + "]", 1, kMaxWidth));
    return v;
  }
  double f64(const std::string& field) {
    const double x = std::bit_cast<double>(u64(field));
    if (!std::isfinite(x)) fail("non-finite value " + std::to_string(x) + " in " + field);
    return x;
  }
  Eigen::VectorXd f64s(Eigen::Index count, const std::string& field) {
    need(8 * static_cast<std::size_t>(count), field);  // before allocating
    Eigen::VectorXd v(count);
    for (Eigen::Index i = 0; i < count; ++i) v(i) = f64(field + "[" + std::to_string(i) + "]");
    return v;
  }
  std::string text(const std::string& field) {
    const auto length = static_cast<std::size_t>(size(field + " length", 0, kMaxNameLength));
    need(length, field);
    std::string s(bytes_.begin() + static_cast<std::ptrdiff_t>(pos_),
                  bytes_.begin() + static_cast<std::ptrdiff_t>(pos_ + length));
    pos_ += length;
    return s;
  }
  // A network's flat parameters: the declared count must be the one its layer widths imply, and the
  // file must hold them, both checked before anything of that size is allocated.
  Eigen::VectorXd params(const std::string& field, const std::vector<Eigen::Index>& layer_widths) {
    std::uint64_t expected = 0;  // widths <= 2^20 and <= 66 layers: no overflow
    for (std::size_t l = 0; l + 1 < layer_widths.size(); ++l) {
      expected += static_cast<std::uint64_t>(layer_widths[l + 1] * (layer_widths[l] + 1));
    }
    const std::uint64_t n = u64(field + ".param_count");
    if (n != expected) {
      fail("size mismatch: " + field + ".param_count is " + std::to_string(n) +
           " but the network's layer sizes need " + std::to_string(expected));
    }
    return f64s(static_cast<Eigen::Index>(expected), field + ".params");
  }

 private:
  const std::filesystem::path& path_;
  const Bytes& bytes_;
  std::size_t pos_ = 0;
};

// The largest file load_checkpoint reads, far above any checkpoint kerb writes (about 0.5 MB for
// the 2 x 100 networks): a bound on the allocation, whatever the file claims to be.
constexpr std::uintmax_t kMaxCheckpointBytes = std::uintmax_t{1} << 32;

// Reads a checkpoint file: a regular file (a pipe would block, a device never end), at most
// kMaxCheckpointBytes, and only its first bytes when they are not the magic.
Bytes read_file(const std::filesystem::path& path) {
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (std::filesystem::is_directory(status)) throw std::runtime_error(where(path) + "is a directory");
  if (std::filesystem::exists(status) && !std::filesystem::is_regular_file(status)) {
    throw std::runtime_error(where(path) + "is not a regular file (a pipe, device or socket)");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    const int err = errno;
    throw std::runtime_error(where(path) + "cannot open (" + std::string(std::strerror(err)) + ")");
  }
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throw std::runtime_error(where(path) + "cannot read its size (" + ec.message() + ")");
  if (size > kMaxCheckpointBytes) {
    throw std::runtime_error(where(path) + std::to_string(size) + " bytes, more than any checkpoint (at most " +
                             std::to_string(kMaxCheckpointBytes) + ")");
  }
  const std::size_t head = std::min<std::size_t>(static_cast<std::size_t>(size), kMagic.size());
  Bytes bytes(head);
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(head));
  bytes.resize(static_cast<std::size_t>(in.gcount()));
  if (bytes.size() == head && std::equal(bytes.begin(), bytes.end(), kMagic.begin())) {
    bytes.resize(static_cast<std::size_t>(size));  // the magic agrees: now the whole file
    in.read(reinterpret_cast<char*>(bytes.data() + head), static_cast<std::streamsize>(bytes.size() - head));
    bytes.resize(head + static_cast<std::size_t>(in.gcount()));  // a file that shrank reads as truncated
  }  // otherwise only the first bytes: the magic check says what is wrong
  if (in.bad()) throw std::runtime_error(where(path) + "read error");
  return bytes;
}

// Builds an object from file data, reporting its own std::invalid_argument as a file error.
template <typename Make>
auto build(Reader& r, const std::string& what, Make make) {
  try {
    return make();
  } catch (const std::invalid_argument& e) {
    r.fail("invalid " + what + ": " + e.what());
  }
}

}  // namespace

void save_checkpoint(const std::filesystem::path& path, const Checkpoint& checkpoint) {
  const Bytes bytes = serialize(path, checkpoint);
  std::filesystem::path temp = path;
  temp += ".tmp." + std::to_string(::getpid());
  try {
    write_file_synced(temp, bytes);
    std::filesystem::rename(temp, path);  // atomic on POSIX: readers see the old file or the new one
  } catch (const std::exception& e) {
    std::error_code ignored;
    std::filesystem::remove(temp, ignored);
    throw std::runtime_error(where(path) + "cannot save: " + e.what());
  }
}

Checkpoint load_checkpoint(const std::filesystem::path& path) {
  const Bytes bytes = read_file(path);
  Reader r(path, bytes);

  // A file shorter than the magic but agreeing with it so far is a truncated checkpoint.
  const std::size_t present = std::min(bytes.size(), kMagic.size());
  if (!std::equal(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(present), kMagic.begin())) {
    r.fail("not a kerb checkpoint (wrong magic: the file does not start with \"KERBCKPT\")");
  }
  (void)r.u64("magic");
  const std::uint32_t version = r.u32("format version");
  if (version < 1 || version > kCheckpointFormatVersion) {
    r.fail("format version " + std::to_string(version) + " is not supported (this build reads versions 1 to " +
           std::to_string(kCheckpointFormatVersion) + ")");
  }

  // Policy.
  const Eigen::Index obs_dim = r.size("policy.obs_dim", 1, kMaxWidth);
  const Eigen::Index act_dim = r.size("policy.act_dim", 1, kMaxWidth);
  PolicyConfig config;
  config.hidden = r.widths("policy.hidden");
  config.init_std = r.f64("policy.init_std");
  config.std_floor = r.f64("policy.std_floor");
  config.output_scale = r.f64("policy.output_scale");
  const Eigen::VectorXd low = r.f64s(act_dim, "policy.action_low");
  const Eigen::VectorXd high = r.f64s(act_dim, "policy.action_high");
  std::vector<Eigen::Index> widths{obs_dim};
  widths.insert(widths.end(), config.hidden.begin(), config.hidden.end());
  widths.push_back(2 * act_dim);
  const Eigen::VectorXd params = r.params("policy", widths);
  GaussianPolicy policy = build(r, "policy settings", [&] {
    return GaussianPolicy(obs_dim, std::vector<double>(low.begin(), low.end()),
                          std::vector<double>(high.begin(), high.end()), config);
  });
  policy.params() = params;

  // Normalizer.
  std::optional<RunningNormalizer> normalizer;
  if (r.flag("has_normalizer")) {
    const Eigen::Index dim = r.size("normalizer.dim", 0, kMaxWidth);
    if (dim != obs_dim) {
      r.fail("size mismatch: normalizer.dim is " + std::to_string(dim) + " but the policy takes " +
             std::to_string(obs_dim) + " observations");
    }
    NormalizerConfig nconfig;
    nconfig.clip = r.f64("normalizer.clip");
    nconfig.epsilon = r.f64("normalizer.epsilon");
    const bool frozen = r.flag("normalizer.frozen");
    const std::uint64_t count = r.u64("normalizer.count");
    const Eigen::VectorXd mean = r.f64s(dim, "normalizer.mean");
    const Eigen::VectorXd m2 = r.f64s(dim, "normalizer.m2");
    normalizer = build(r, "normalizer", [&] {
      RunningNormalizer n(dim, nconfig);
      n.set_statistics(count, mean, m2);
      n.set_frozen(frozen);
      return n;
    });
  }

  // Critics.
  std::vector<NamedCritic> critics;
  const Eigen::Index critic_count = r.size("critic_count", 0, kMaxCritics);
  for (Eigen::Index i = 0; i < critic_count; ++i) {
    const std::string field = "critic " + std::to_string(i);
    std::string name = r.text(field + ".name");
    const Eigen::Index state_dim = r.size(field + ".state_dim", 1, kMaxWidth);
    CriticConfig cconfig;
    cconfig.hidden = r.widths(field + ".hidden");
    cconfig.output_scale = r.f64(field + ".output_scale");
    std::vector<Eigen::Index> critic_widths{state_dim};
    critic_widths.insert(critic_widths.end(), cconfig.hidden.begin(), cconfig.hidden.end());
    critic_widths.push_back(1);
    const Eigen::VectorXd critic_params = r.params(field, critic_widths);
    Critic critic = build(r, field + " settings", [&] { return Critic(state_dim, cconfig); });
    critic.params() = critic_params;
    critics.push_back({std::move(name), std::move(critic)});
  }

  // The algorithm's state (version 2).
  NamedValues algorithm_state;
  if (version >= 2) {
    const Eigen::Index entries = r.size("state_count", 0, kMaxStateEntries);
    for (Eigen::Index i = 0; i < entries; ++i) {
      const std::string field = "algorithm state " + std::to_string(i);
      std::string name = r.text(field + ".name");
      const Eigen::Index count = r.size(field + ".value_count", 0, kMaxWidth);
      const Eigen::VectorXd values = r.f64s(count, field + " ('" + name + "').values");
      algorithm_state.emplace_back(std::move(name), std::vector<double>(values.begin(), values.end()));
    }
  }

  // The training state (version 3).
  NamedWords training_state;
  if (version >= 3) {
    const Eigen::Index entries = r.size("training_entry_count", 0, kMaxTrainingEntries);
    for (Eigen::Index i = 0; i < entries; ++i) {
      const std::string field = "training state " + std::to_string(i);
      std::string name = r.text(field + ".name");
      const Eigen::Index count = r.size(field + " ('" + name + "').word_count", 0, kMaxTrainingWords);
      const std::string words_field = field + " ('" + name + "').words";
      r.need(8 * static_cast<std::size_t>(count), words_field);
      std::vector<std::uint64_t> words(static_cast<std::size_t>(count));
      for (std::uint64_t& x : words) x = r.u64(words_field);
      training_state.emplace_back(std::move(name), std::move(words));
    }
  }

  const std::size_t hashed = r.offset();
  const std::uint64_t stored = r.u64("checksum");
  if (stored != fnv1a(bytes.data(), hashed)) r.fail("checksum mismatch (the file is corrupted)");
  if (r.remaining() != 0) r.fail(std::to_string(r.remaining()) + " unexpected bytes after the checksum");
  return Checkpoint{std::move(policy), std::move(normalizer), std::move(critics), std::move(algorithm_state),
                    std::move(training_state), version};
}

}  // namespace kerb::agents
