// kerb_training's own contract, beyond what the CLI's end-to-end tests (tests/cli) see of it: the
// hooks (when each is called, with what), the stop flag and what a stop leaves, resuming through the
// library, the refusals and their messages, and the folder lock within one process.
#include "kerb/training/run.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "kerb/sim/config.hpp"
#include "kerb/training/folder_lock.hpp"

namespace kerb::training {
namespace {

namespace fs = std::filesystem;

// A fresh folder under the system's temporary folder, removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    const std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    path_ = fs::temp_directory_path() / ("kerb_training_test_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

std::string read(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::size_t lines(const fs::path& file) {
  const std::string text = read(file);
  return static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n'));
}

// A short lane-keeping run: 3 epochs of 2 policy updates, a checkpoint every epoch.
RunOptions short_run(const fs::path& out) {
  RunOptions o;
  o.preset.task = "lane_keeping";
  o.preset.overrides = {"train.iterations_per_epoch=2", "train.checkpoint_every=1"};
  o.algo = "ppo";
  o.out = out.string();
  o.seed = 4;
  o.epochs = 3;
  o.threads = 1;
  return o;
}

template <class F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no exception)";
}

TEST(TrainRun, CallsItsHooksInOrderWithTheEpochsStatistics) {
  TempDir tmp;
  RunOptions o = short_run(tmp.path() / "run");
  o.video_every = 2;
  std::vector<std::string> events;
  std::vector<std::string> said;
  RunHooks hooks;
  hooks.say = [&](const std::string& line) { said.push_back(line); };
  hooks.poll = [&] { events.push_back("poll"); };
  hooks.on_epoch = [&](const EpochReport& r) {
    events.push_back("epoch " + std::to_string(r.stats.epoch));
    EXPECT_EQ(r.epochs_before, 0);
    EXPECT_GE(r.elapsed_s, 0.0);
    EXPECT_EQ(r.trainer.iterations_done(), 2 * r.stats.epoch);
    EXPECT_EQ(r.columns.front().name, "epoch");
    // The epoch's row is in progress.csv before the hook, its checkpoint not yet.
    EXPECT_EQ(lines(tmp.path() / "run" / "progress.csv"), 1 + static_cast<std::size_t>(r.stats.epoch));
    EXPECT_FALSE(fs::exists(tmp.path() / "run" / "checkpoints" /
                            ("epoch_000" + std::to_string(r.stats.epoch) + ".kerbckpt")));
  };
  hooks.render_video = [&](const VideoRequest& v) {
    events.push_back("video " + std::to_string(v.epoch));
    EXPECT_EQ(v.path, tmp.path() / "run" / "videos" / ("epoch_000" + std::to_string(v.epoch) + ".mp4"));
    EXPECT_EQ(v.algorithm, "ppo");
    EXPECT_EQ(v.task.name(), "lane_keeping");
    EXPECT_TRUE(fs::is_directory(v.path.parent_path()));
  };
  const RunResult r = train_run(o, hooks);
  // Once before the first update and once after each; a video at every second epoch and the last.
  const std::vector<std::string> expected{"poll",    "poll",    "poll", "epoch 1", "poll",    "poll",
                                          "epoch 2", "video 2", "poll", "poll",    "epoch 3", "video 3"};
  EXPECT_EQ(events, expected);
  EXPECT_FALSE(r.stopped);
  EXPECT_EQ(r.checkpoint, tmp.path() / "run" / "checkpoints" / "final.kerbckpt");
  EXPECT_TRUE(fs::exists(r.checkpoint));
  EXPECT_EQ(r.epochs, 3);
  EXPECT_EQ(r.epochs_done, 3);
  EXPECT_EQ(r.iterations_done, 6);
  ASSERT_TRUE(r.last_epoch.has_value());
  EXPECT_EQ(r.last_epoch->epoch, 3);
  ASSERT_EQ(said.size(), 2u);
  EXPECT_TRUE(
      said[0].starts_with("kerb train: ppo on lane_keeping | 4 learners x 16 steps, 2 iterations per epoch"))
      << said[0];
  EXPECT_EQ(said[1], r.message);
  EXPECT_TRUE(r.message.starts_with("kerb train: done;")) << r.message;
}

TEST(TrainRun, StopsAtTheFlagKeepsWhatItTrainedAndResumesToTheUnbrokenRun) {
  TempDir tmp;
  const RunResult unbroken = train_run(short_run(tmp.path() / "unbroken"));
  std::atomic<bool> stop{false};
  int updates = 0;
  RunHooks hooks;
  hooks.stop_flag = &stop;
  hooks.poll = [&] {
    if (updates++ == 3) stop = true;  // after the third update: in the second epoch
  };
  hooks.stop_cause = [] { return std::string("a test"); };
  const fs::path dir = tmp.path() / "stopped";
  const RunResult r = train_run(short_run(dir), hooks);
  EXPECT_TRUE(r.stopped);
  EXPECT_EQ(r.cause, "a test");
  EXPECT_EQ(r.epochs_done, 1);
  EXPECT_EQ(r.iterations_done, 3);
  EXPECT_EQ(r.checkpoint, dir / "checkpoints" / "interrupted.kerbckpt");
  EXPECT_TRUE(fs::exists(r.checkpoint));
  EXPECT_FALSE(fs::exists(dir / "checkpoints" / "final.kerbckpt"));
  EXPECT_TRUE(
      read(dir / "INCOMPLETE").starts_with("interrupted by a test after 1 of 3 epochs (3 policy updates)"));
  EXPECT_TRUE(r.message.starts_with("kerb train: interrupted by a test after 1 of 3 epochs")) << r.message;
  EXPECT_EQ(lines(dir / "progress.csv"), 2u);
  EXPECT_EQ(lines(dir / "iterations.csv"), 4u);

  RunOptions again;
  again.resume = dir.string();
  again.threads = 2;  // results do not depend on it
  std::vector<int> before;
  RunHooks resumed;
  resumed.on_epoch = [&](const EpochReport& e) { before.push_back(e.epochs_before); };
  const RunResult done = train_run(again, resumed);
  EXPECT_FALSE(done.stopped);
  EXPECT_EQ(before, (std::vector<int>{1, 1}));
  EXPECT_EQ(done.iterations_done, 6);
  EXPECT_EQ(read(done.checkpoint), read(unbroken.checkpoint));
  EXPECT_EQ(read(dir / "iterations.csv"), read(tmp.path() / "unbroken" / "iterations.csv"));
  EXPECT_FALSE(fs::exists(dir / "INCOMPLETE"));
  EXPECT_FALSE(fs::exists(dir / "checkpoints" / "interrupted.kerbckpt"));
  EXPECT_NE(message_of([&] { train_run(again); }).find("already finished"), std::string::npos);
}

TEST(TrainRun, RefusesBadOptionsWithKerbTrainsMessagesAndWritesNothing) {
  TempDir tmp;
  const fs::path dir = tmp.path() / "run";
  auto refusal = [&](auto change) {
    RunOptions o = short_run(dir);
    change(o);
    return message_of([&] { train_run(o); });
  };
  EXPECT_EQ(refusal([](RunOptions& o) { o.algo = "sac"; }),
            "--algo: sac not in {ppo,cpo,pcpo,trpo,ppo-lag,trpo-lag,pid-lag}");
  EXPECT_EQ(refusal([](RunOptions& o) { o.seed = -2; }),
            "--seed: '-2' is not a seed: give an integer from 0 to 9223372036854775807");
  EXPECT_EQ(refusal([](RunOptions& o) { o.epochs = 0; }), "--epochs: Value 0 not in range 1 to 1000000");
  EXPECT_EQ(refusal([](RunOptions& o) { o.epochs = kMaxEpochs + 1; }),
            "--epochs: Value 1000001 not in range 1 to 1000000");
  EXPECT_EQ(refusal([](RunOptions& o) { o.threads = -1; }), "--threads: Value -1 not in range 1 to 1024");
  EXPECT_EQ(refusal([](RunOptions& o) { o.preset.overrides.push_back("train.epoch=3"); }),
            "unknown configuration key: --set train.epoch (misspelt, or not used by this command)");
  EXPECT_EQ(refusal([](RunOptions& o) { o.resume = o.out; }),
            "give --out DIR to start a run or --resume DIR to continue one (not both)");
  EXPECT_EQ(refusal([](RunOptions& o) { o.video_every = 1; }),
            "train_run: video_every > 0 needs a render_video hook");
  EXPECT_THROW(
      {
        RunOptions o = short_run(dir);
        o.algo = "sac";
        train_run(o);
      },
      sim::ConfigError);
  EXPECT_FALSE(fs::exists(dir));
}

TEST(TrainRun, RefusesAFolderThatHoldsARunUnlessForcedAndAFolderInUse) {
  TempDir tmp;
  const fs::path dir = tmp.path() / "run";
  RunOptions o = short_run(dir);
  o.epochs = 1;
  train_run(o);
  const std::string expected =
      "run folder '" + dir.string() +
      "' already holds a run (progress.csv); choose another --out or pass --force to "
      "overwrite it";
  try {
    train_run(o);
    ADD_FAILURE() << "a second run into the folder was not refused";
  } catch (const RunFolderError& e) {
    EXPECT_EQ(e.what(), expected);
  }
  o.force = true;
  {
    const FolderLock held(dir, "a test");  // another holder, in this very process
    EXPECT_NE(message_of([&] { train_run(o); }).find("is in use by another kerb process (pid"),
              std::string::npos);
  }
  EXPECT_FALSE(train_run(o).stopped);  // the lock went with its holder
}

TEST(TrainRun, NamesEpochCheckpoints) {
  EXPECT_EQ(checkpoint_epoch("epoch_0007.kerbckpt"), 7);
  EXPECT_EQ(checkpoint_epoch("epoch_123456789.kerbckpt"), 123456789);
  EXPECT_EQ(checkpoint_epoch("epoch_1234567890.kerbckpt"), -1);
  EXPECT_EQ(checkpoint_epoch("epoch_.kerbckpt"), -1);
  EXPECT_EQ(checkpoint_epoch("epoch_0x1.kerbckpt"), -1);
  EXPECT_EQ(checkpoint_epoch("final.kerbckpt"), -1);
  EXPECT_EQ(checkpoint_epoch("epoch_0007.kerbckpt.tmp.12"), -1);
  EXPECT_EQ(format_number(0.1234567), "0.123457");
  EXPECT_EQ(format_number(std::numeric_limits<double>::infinity()), "nan");
  EXPECT_FALSE(build_info().cxx_flags.empty());
  EXPECT_FALSE(build_info().git_commit.empty());
}

}  // namespace
}  // namespace kerb::training
