#include "kerb/agents/checkpoint.hpp"

#include <sys/stat.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace kerb::agents {
namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<unsigned char>;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

// A checkpoint whose every number has all 64 bits in play: random parameters, bounds and statistics.
Checkpoint make_checkpoint() {
  sim::Rng rng(61);
  PolicyConfig config;
  config.hidden = {5, 4};
  config.init_std = 0.1234567890123;
  config.std_floor = 2.5e-3;
  config.output_scale = 0.03;
  GaussianPolicy policy(2, {-0.7853981633974483}, {0.7853981633974483}, config);
  policy.init(rng);
  for (double& p : policy.params()) p += 1e-3 * rng.normal();
  RunningNormalizer normalizer(2, NormalizerConfig{.clip = 7.5, .epsilon = 1e-7});
  MatrixXd obs(2, 37);
  for (double& x : obs.reshaped()) x = rng.normal();
  normalizer.update(obs);
  normalizer.set_frozen(true);
  Critic value(2, CriticConfig{.hidden = {6}, .output_scale = 0.5});
  Critic risk(2, CriticConfig{.hidden = {3, 3, 3}, .output_scale = 1.0});
  value.init(rng);
  risk.init(rng);
  return Checkpoint{std::move(policy),
                    std::move(normalizer),
                    {{"value", std::move(value)}, {"risk", std::move(risk)}},
                    {{"pid.lambda", {1.0 / 3.0}}, {"pid.history", {0.0, -3.3e-300, 12345.678901234567}}, {"e", {}}},
                    {{"counters", {3, 0, 75, 4800}}, {"stream", {~std::uint64_t{0}, 0, 1, 2, 0, 0x7ff8000000000000}}, {"", {}}},
                    kCheckpointFormatVersion};
}

// FNV-1a, 64-bit: the checksum checkpoint.hpp specifies, for files edited by the tests.
std::uint64_t fnv1a(const std::vector<unsigned char>& bytes, std::size_t size) {
  std::uint64_t hash = 0xcbf29ce484222325ULL;
  for (std::size_t i = 0; i < size; ++i) {
    hash ^= bytes[i];
    hash *= 0x100000001b3ULL;
  }
  return hash;
}

bool same_bits(const VectorXd& a, const VectorXd& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0;
}

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fs::path(::testing::TempDir()) /
        ("kerb_checkpoint_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  Bytes read(const fs::path& p) const {
    std::ifstream in(p, std::ios::binary);
    return Bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }
  void write(const fs::path& p, const Bytes& bytes) const {
    fs::remove(
        p);  // a new file: ext4 flushes a file truncated and rewritten in place (auto_da_alloc), slowly
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  }
  // The error load_checkpoint() gives for a file holding `bytes`.
  std::string load_error(const Bytes& bytes) const {
    const fs::path p = dir_ / "bad.ckpt";
    write(p, bytes);
    try {
      load_checkpoint(p);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "(loaded without error)";
  }
  // A good file's bytes.
  Bytes good_bytes() const {
    const fs::path p = dir_ / "good.ckpt";
    save_checkpoint(p, make_checkpoint());
    return read(p);
  }
  // Offset of policy.param_count in the layout documented in checkpoint.hpp (hidden {5, 4}, 1 action).
  static std::size_t policy_param_count_offset() { return 8 + 4 + 8 * (3 + 2) + 8 * 3 + 8 * 2; }
  // Overwrites the little-endian u64 at `offset`.
  static void put_u64(Bytes& bytes, std::size_t offset, std::uint64_t x) {
    for (int i = 0; i < 8; ++i)
      bytes[offset + static_cast<std::size_t>(i)] = static_cast<unsigned char>(x >> (8 * i));
  }

  fs::path dir_;
};

TEST_F(CheckpointTest, RoundTripIsBitExact) {
  const Checkpoint saved = make_checkpoint();
  const fs::path p = dir_ / "agent.ckpt";
  save_checkpoint(p, saved);
  const Checkpoint loaded = load_checkpoint(p);

  const GaussianPolicy &a = saved.policy, &b = loaded.policy;
  EXPECT_TRUE(same_bits(a.params(), b.params()));
  EXPECT_TRUE(same_bits(a.action_low(), b.action_low()));
  EXPECT_TRUE(same_bits(a.action_high(), b.action_high()));
  EXPECT_EQ(b.observation_dim(), 2);
  EXPECT_EQ(b.config().hidden, a.config().hidden);
  EXPECT_EQ(std::bit_cast<std::uint64_t>(b.config().init_std),
            std::bit_cast<std::uint64_t>(a.config().init_std));
  EXPECT_EQ(b.config().std_floor, a.config().std_floor);
  EXPECT_EQ(b.config().output_scale, a.config().output_scale);
  EXPECT_EQ(b.sigma_bias(), a.sigma_bias());

  ASSERT_TRUE(loaded.normalizer.has_value());
  EXPECT_EQ(loaded.normalizer->count(), 37u);
  EXPECT_TRUE(same_bits(loaded.normalizer->mean(), saved.normalizer->mean()));
  EXPECT_TRUE(same_bits(loaded.normalizer->m2(), saved.normalizer->m2()));
  EXPECT_TRUE(loaded.normalizer->frozen());
  EXPECT_EQ(loaded.normalizer->config().clip, 7.5);
  EXPECT_EQ(loaded.normalizer->config().epsilon, 1e-7);

  ASSERT_EQ(loaded.critics.size(), 2u);
  EXPECT_EQ(loaded.critics[0].name, "value");
  EXPECT_EQ(loaded.critics[1].name, "risk");
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_TRUE(same_bits(loaded.critics[i].critic.params(), saved.critics[i].critic.params()));
    EXPECT_EQ(loaded.critics[i].critic.config().hidden, saved.critics[i].critic.config().hidden);
  }

  ASSERT_EQ(loaded.algorithm_state.size(), 3u);
  EXPECT_EQ(loaded.algorithm_state, saved.algorithm_state);  // names and values, exactly
  EXPECT_EQ(loaded.training_state, saved.training_state);    // every word, exactly
  EXPECT_EQ(loaded.format_version, kCheckpointFormatVersion);

  // Same bits in, same bits out: the loaded policy acts exactly like the saved one.
  const MatrixXd states = MatrixXd::Random(2, 9);
  PolicyWorkspace wa, wb;
  a.forward(states, wa);
  b.forward(states, wb);
  EXPECT_EQ(wa.mean, wb.mean);
  EXPECT_EQ(wa.stddev, wb.stddev);
  // And saving it again reproduces the file byte for byte.
  save_checkpoint(dir_ / "again.ckpt", loaded);
  EXPECT_EQ(read(dir_ / "again.ckpt"), read(p));
}

TEST_F(CheckpointTest, RoundTripWithoutNormalizerOrCritics) {
  Checkpoint c = make_checkpoint();
  c.normalizer.reset();
  c.critics.clear();
  save_checkpoint(dir_ / "policy.ckpt", c);
  const Checkpoint loaded = load_checkpoint(dir_ / "policy.ckpt");
  EXPECT_FALSE(loaded.normalizer.has_value());
  EXPECT_TRUE(loaded.critics.empty());
  EXPECT_TRUE(same_bits(loaded.policy.params(), c.policy.params()));
}

TEST_F(CheckpointTest, SaveReplacesAnExistingFileAndLeavesNoTemporary) {
  Checkpoint c = make_checkpoint();
  const fs::path p = dir_ / "agent.ckpt";
  save_checkpoint(p, c);
  c.policy.params().setConstant(0.25);
  save_checkpoint(p, c);
  EXPECT_EQ(load_checkpoint(p).policy.params(), c.policy.params());
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1);
}

TEST_F(CheckpointTest, SaveRefusesNonFiniteValuesAndKeepsTheExistingCheckpoint) {
  Checkpoint c = make_checkpoint();
  const fs::path p = dir_ / "agent.ckpt";
  save_checkpoint(p, c);
  const Bytes before = read(p);
  c.policy.params()(3) = std::numeric_limits<double>::quiet_NaN();
  try {
    save_checkpoint(p, c);
    FAIL() << "saved a NaN";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), HasSubstr(p.string()));
    EXPECT_THAT(e.what(), HasSubstr("non-finite"));
    EXPECT_THAT(e.what(), HasSubstr("policy.params[3]"));
  }
  EXPECT_EQ(read(p), before);
}

TEST_F(CheckpointTest, SaveIntoAMissingDirectoryNamesTheFile) {
  const fs::path p = dir_ / "no_such_dir" / "agent.ckpt";
  try {
    save_checkpoint(p, make_checkpoint());
    FAIL() << "saved into a missing directory";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), HasSubstr(p.string()));
    EXPECT_THAT(e.what(), HasSubstr("cannot save"));
  }
}

TEST_F(CheckpointTest, MissingFileIsReportedWithItsName) {
  const fs::path p = dir_ / "missing.ckpt";
  try {
    load_checkpoint(p);
    FAIL() << "loaded a missing file";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), HasSubstr(p.string()));
    EXPECT_THAT(e.what(), HasSubstr("cannot open"));
  }
}

TEST_F(CheckpointTest, WrongMagicIsReported) {
  Bytes bytes = good_bytes();
  bytes[0] = 'X';
  EXPECT_THAT(load_error(bytes), HasSubstr("wrong magic"));
  EXPECT_THAT(load_error(Bytes{'h', 'e', 'l', 'l', 'o'}), HasSubstr("wrong magic"));
  EXPECT_THAT(load_error(bytes), HasSubstr("bad.ckpt"));
}

TEST_F(CheckpointTest, UnsupportedFormatVersionIsReported) {
  Bytes bytes = good_bytes();
  bytes[8] = 99;
  EXPECT_THAT(load_error(bytes), HasSubstr("format version 99 is not supported"));
}

TEST_F(CheckpointTest, EveryTruncationIsReportedAsTruncated) {
  const Bytes bytes = good_bytes();
  for (std::size_t size = 0; size < bytes.size(); ++size) {
    const std::string error =
        load_error(Bytes(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(size)));
    ASSERT_THAT(error, HasSubstr("truncated"))
        << "file cut to " << size << " of " << bytes.size() << " bytes";
  }
}

TEST_F(CheckpointTest, ParameterCountThatDoesNotFitTheSizesIsASizeMismatch) {
  Bytes bytes = good_bytes();
  const std::size_t offset = policy_param_count_offset();
  // 2 -> 5 -> 4 -> 2: 15 + 24 + 10 = 49 parameters; the layout puts that count here.
  ASSERT_EQ(bytes[offset], 49);
  put_u64(bytes, offset, 48);
  EXPECT_THAT(load_error(bytes), HasSubstr("size mismatch: policy.param_count is 48"));
  put_u64(bytes, offset, std::numeric_limits<std::uint64_t>::max());  // must not try to allocate it
  EXPECT_THAT(load_error(bytes), HasSubstr("size mismatch"));
}

TEST_F(CheckpointTest, HugeCorruptedLayerWidthIsASizeMismatchNotAnAllocation) {
  Bytes bytes = good_bytes();
  put_u64(bytes, 8 + 4 + 8 * 3, 1u << 20);  // policy.hidden[0]: 5 -> 2^20, ~2^21 parameters declared as 49
  EXPECT_THAT(load_error(bytes), HasSubstr("size mismatch: policy.param_count is 49"));
  put_u64(bytes, 8 + 4 + 8 * 3, (1u << 20) + 1);  // beyond the widest layer a checkpoint may declare
  EXPECT_THAT(load_error(bytes), HasSubstr("size out of range: policy.hidden[0]"));
}

// A pipe would block a whole-file read and a device never end it: neither is read at all.
TEST_F(CheckpointTest, PipesAndDevicesAreRefusedBeforeAnyRead) {
  const fs::path fifo = dir_ / "fifo.kerbckpt";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_THAT([&] { load_checkpoint(fifo); },
              ThrowsMessage<std::runtime_error>(HasSubstr("is not a regular file")));
  EXPECT_THAT([&] { load_checkpoint("/dev/zero"); },
              ThrowsMessage<std::runtime_error>(HasSubstr("is not a regular file")));
}

// A large file that is not a checkpoint is refused on its first bytes (and a sparse 5 GiB one on its size).
TEST_F(CheckpointTest, LargeFilesAreRefusedWithoutReadingThem) {
  const fs::path big = dir_ / "big.kerbckpt";
  {
    std::ofstream out(big, std::ios::binary);
    out << "KERBCKPT";
  }
  fs::resize_file(big, std::uintmax_t{5} << 30);  // sparse: no disk used
  EXPECT_THAT([&] { load_checkpoint(big); }, ThrowsMessage<std::runtime_error>(HasSubstr("more than any checkpoint")));
  fs::resize_file(big, std::uintmax_t{1} << 30);
  {
    std::fstream out(big, std::ios::binary | std::ios::in | std::ios::out);
    out << "NOTACKPT";
  }
  EXPECT_THAT([&] { load_checkpoint(big); }, ThrowsMessage<std::runtime_error>(HasSubstr("wrong magic")));
}

TEST_F(CheckpointTest, DirectoryIsReportedAsSuch) {
  EXPECT_THROW(
      {
        try {
          load_checkpoint(dir_);
        } catch (const std::runtime_error& e) {
          EXPECT_THAT(e.what(), HasSubstr("is a directory"));
          throw;
        }
      },
      std::runtime_error);
}

TEST_F(CheckpointTest, NonFiniteValueIsReportedWithItsField) {
  Bytes bytes = good_bytes();
  put_u64(bytes, policy_param_count_offset() + 8 + 8 * 5,
          std::bit_cast<std::uint64_t>(std::numeric_limits<double>::infinity()));
  EXPECT_THAT(load_error(bytes), HasSubstr("non-finite value inf in policy.params[5]"));
}

TEST_F(CheckpointTest, SettingsOutOfRangeAreReported) {
  Bytes bytes = good_bytes();
  // policy.std_floor (after the hidden sizes and init_std) set above init_std.
  put_u64(bytes, 8 + 4 + 8 * 5 + 8, std::bit_cast<std::uint64_t>(1.0));
  EXPECT_THAT(load_error(bytes), HasSubstr("invalid policy settings"));
}

TEST_F(CheckpointTest, CorruptedBitIsACheckSumMismatch) {
  Bytes bytes = good_bytes();
  bytes[policy_param_count_offset() + 8 + 8 * 2] ^= 1;  // lowest mantissa bit of policy.params[2]
  EXPECT_THAT(load_error(bytes), HasSubstr("checksum mismatch"));
}

TEST_F(CheckpointTest, Versions1And2WithoutTrainingStateAreStillRead) {
  Checkpoint saved = make_checkpoint();
  saved.algorithm_state.clear();
  saved.training_state.clear();
  save_checkpoint(dir_ / "v3.ckpt", saved);
  const Bytes v3 = read(dir_ / "v3.ckpt");
  // Version 2 is version 3 without the training entry count (an empty state: the 8 bytes before the
  // checksum), version 1 also without the state count before it.
  for (const unsigned version : {2u, 1u}) {
    SCOPED_TRACE(version);
    Bytes bytes = v3;
    bytes[8] = static_cast<unsigned char>(version);
    bytes.erase(bytes.end() - 8 - 8 * (3 - version), bytes.end() - 8);
    put_u64(bytes, bytes.size() - 8, fnv1a(bytes, bytes.size() - 8));
    write(dir_ / "old.ckpt", bytes);
    const Checkpoint loaded = load_checkpoint(dir_ / "old.ckpt");
    EXPECT_TRUE(same_bits(loaded.policy.params(), saved.policy.params()));
    EXPECT_EQ(loaded.critics.size(), 2u);
    EXPECT_TRUE(loaded.algorithm_state.empty());
    EXPECT_TRUE(loaded.training_state.empty());
    EXPECT_EQ(loaded.format_version, version);
    // The same bytes labelled one version later lack that version's last count: truncated.
    bytes[8] = static_cast<unsigned char>(version + 1);
    put_u64(bytes, bytes.size() - 8, fnv1a(bytes, bytes.size() - 8));
    EXPECT_THAT(load_error(bytes), HasSubstr(version == 2 ? "training_entry_count" : "state_count"));
  }
}

TEST_F(CheckpointTest, TrainingStateWordCountBeyondTheFileIsASizeErrorNotAnAllocation) {
  Checkpoint c = make_checkpoint();
  c.training_state = {{"w", {7}}};
  save_checkpoint(dir_ / "w.ckpt", c);
  Bytes bytes = read(dir_ / "w.ckpt");
  put_u64(bytes, bytes.size() - 24, std::uint64_t{1} << 60);  // the word count of 'w'
  put_u64(bytes, bytes.size() - 8, fnv1a(bytes, bytes.size() - 8));
  EXPECT_THAT(load_error(bytes), HasSubstr("training state 0 ('w').word_count = 1152921504606846976"));
  put_u64(bytes, bytes.size() - 24, 1000);  // in range, but beyond the file
  put_u64(bytes, bytes.size() - 8, fnv1a(bytes, bytes.size() - 8));
  EXPECT_THAT(load_error(bytes), HasSubstr("truncated file: training state 0 ('w').words needs 8000 bytes"));
}

TEST_F(CheckpointTest, NonFiniteAlgorithmStateIsNeverWritten) {
  Checkpoint c = make_checkpoint();
  c.algorithm_state[1].second[2] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT([&] { save_checkpoint(dir_ / "nan.ckpt", c); },
              ThrowsMessage<std::runtime_error>(HasSubstr("algorithm state 'pid.history'")));
  EXPECT_FALSE(fs::exists(dir_ / "nan.ckpt"));
}

TEST_F(CheckpointTest, TrailingBytesAreReported) {
  Bytes bytes = good_bytes();
  bytes.push_back(0);
  EXPECT_THAT(load_error(bytes), HasSubstr("1 unexpected bytes after the checksum"));
}

}  // namespace
}  // namespace kerb::agents
