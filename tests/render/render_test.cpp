// Headless rendering checked on real frames and real files: the context opens without a display,
// a known scene has the car's colour where the car is and the road's on the road, a written video
// reads back with the right frame count, size and changing content, and a writer that cannot open
// says so.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <memory>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "kerb/render/episode.hpp"
#include "kerb/render/frame.hpp"
#include "kerb/render/gl_context.hpp"
#include "kerb/render/scene.hpp"
#include "kerb/render/task_video.hpp"
#include "kerb/render/video.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/sim/rng.hpp"
#include "kerb/studies/intersection_evaluation.hpp"
#include "kerb/tasks/task.hpp"

namespace kerb::render {
namespace {

namespace fs = std::filesystem;

// A counter-clockwise circle road of radius 100 m centred at the origin, starting at (100, 0).
sim::Road circle_road() {
  std::vector<sim::SurveyPoint> pts;
  for (int i = 0; i < 400; ++i) {
    const double a = 2 * std::numbers::pi * i / 400;
    pts.push_back({100.0 * std::cos(a), 100.0 * std::sin(a)});
  }
  return sim::Road::from_points(pts, sim::RoadOptions{}, "circle");
}

// A fresh scratch folder per test.
fs::path temp_dir() {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::temp_directory_path() / (std::string("kerb_render_test_") + info->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

cv::Vec3b pixel(const std::uint8_t* rgba, int width, int x, int y) {  // as BGR
  const std::uint8_t* p = rgba + 4 * (static_cast<std::size_t>(y) * width + x);
  return {p[2], p[1], p[0]};
}

TEST(GlContext, OpensHeadlessWithMultisamplingOrSupersampling) {
  const GlContext context(160, 120, AntiAliasing{4, 1});
  EXPECT_EQ(context.width(), 160);
  EXPECT_GE(context.samples(), 2);
  const GlContext supersampled(160, 120);
  EXPECT_EQ(supersampled.supersample(), 2);
  EXPECT_EQ(supersampled.samples(), 1);
  EXPECT_THAT(context.description(), testing::HasSubstr("Mesa"));
  EXPECT_THAT([] { GlContext(4, 4); }, testing::ThrowsMessage<RenderError>(testing::HasSubstr("frame size")));
}

TEST(Scene, TheCarIsWhereItIsAndTheRoadIsRoad) {
  GlContext context(320, 240);
  Scene scene{sim::VehicleParams{}};
  scene.set_road(circle_road());
  // The car on the road at (100, 0) heading north; the top camera looks straight down at it, its
  // heading pointing up the image.
  CarPose car;
  car.x_m = 100.0;
  car.y_m = 0.0;
  car.yaw_rad = std::numbers::pi / 2;
  car.colour = {1.0f, 0.0f, 0.0f};
  const std::uint8_t* frame = scene.draw(context, {&car, 1}, Camera::kTop);
  // At 40 m height with a 50 degree field of view, 240 pixels span 37.3 m: 6.4 pixels per metre.
  // 1.5 m ahead of the CG, on the bonnet in front of the cabin: the car's red (lit, so the red channel
  // dominates).
  const cv::Vec3b centre = pixel(frame, 320, 160, 110);
  EXPECT_GT(centre[2], 120) << "BGR " << centre;
  EXPECT_LT(centre[1], 60);
  EXPECT_LT(centre[0], 60);
  // 6 m ahead and 0.8 m left of the car, inside the 3 m lane: asphalt grey (R, G and B within a few
  // levels).
  const cv::Vec3b road = pixel(frame, 320, 160 - 5, 120 - 38);
  EXPECT_NEAR(road[0], road[2], 12) << "BGR " << road;
  EXPECT_NEAR(road[1], road[2], 12) << "BGR " << road;
  EXPECT_LT(road[2], 110);
  // 10 m beyond the lane: grass, green.
  const cv::Vec3b grass = pixel(frame, 320, 160 + 70, 120);
  EXPECT_GT(grass[1], grass[2] + 20) << "BGR " << grass;
  EXPECT_GT(grass[1], grass[0] + 20);
  // The static mesh is decimated: far fewer vertices than the road's ~42 000 samples.
  EXPECT_LT(scene.static_vertex_count(), 20000u);
}

// 2 x 2 supersampling must be exactly the mean of each 2 x 2 block of the same scene drawn at twice
// the size without anti-aliasing (the reference: OpenCV's area filter), and must really smooth:
// pixels that are neither of the two colours across the car's and the markings' edges.
TEST(Scene, SupersamplingIsTheBoxMeanOfTheFrameDrawnAtTwiceTheSize) {
  Scene scene{sim::VehicleParams{}};
  scene.set_road(circle_road());
  CarPose car;
  car.x_m = 100.0;
  car.yaw_rad = std::numbers::pi / 2 + 0.3;  // edges at an angle to the pixel grid
  GlContext large(320, 240, AntiAliasing{1, 1});
  const cv::Mat drawn(240, 320, CV_8UC4,
                      const_cast<std::uint8_t*>(scene.draw(large, {&car, 1}, Camera::kChase)));
  cv::Mat expected;
  cv::resize(drawn, expected, cv::Size(160, 120), 0, 0, cv::INTER_AREA);
  GlContext supersampled(160, 120, AntiAliasing{1, 2});
  const cv::Mat frame(120, 160, CV_8UC4,
                      const_cast<std::uint8_t*>(scene.draw(supersampled, {&car, 1}, Camera::kChase)));
  EXPECT_EQ(cv::norm(frame, expected, cv::NORM_INF), 0.0);
  GlContext aliased(160, 120, AntiAliasing{1, 1});
  const cv::Mat hard(120, 160, CV_8UC4,
                     const_cast<std::uint8_t*>(scene.draw(aliased, {&car, 1}, Camera::kChase)));
  // Colours in the frame: anti-aliasing adds the in-between shades along every edge.
  const auto shades = [](const cv::Mat& rgba) {
    std::set<std::uint32_t> seen;
    for (int y = 0; y < rgba.rows; ++y)
      for (int x = 0; x < rgba.cols; ++x) seen.insert(rgba.at<std::uint32_t>(y, x));
    return seen.size();
  };
  EXPECT_GT(shades(frame), 2 * shades(hard));
}

// A scene outlives the context that drew it, and draws the same frame in a new context made at the
// same address (its vertex buffer is uploaded again, not looked up by address).
TEST(Scene, OutlivesItsContextAndDrawsInTheNextOne) {
  Scene scene{sim::VehicleParams{}};
  scene.set_road(circle_road());
  CarPose car;
  car.x_m = 100.0;
  car.yaw_rad = std::numbers::pi / 2;
  std::optional<GlContext> context;
  context.emplace(160, 120, AntiAliasing{1, 1});
  const std::uint64_t first_id = context->id();
  const cv::Mat first =
      cv::Mat(120, 160, CV_8UC4, const_cast<std::uint8_t*>(scene.draw(*context, {&car, 1}, Camera::kChase)))
          .clone();
  context.reset();
  context.emplace(160, 120, AntiAliasing{1, 1});
  EXPECT_NE(context->id(), first_id);
  const cv::Mat second(120, 160, CV_8UC4,
                       const_cast<std::uint8_t*>(scene.draw(*context, {&car, 1}, Camera::kChase)));
  EXPECT_EQ(cv::norm(first, second, cv::NORM_INF), 0.0);
  context.reset();  // before the scene, whose destructor must not touch it
}

TEST(Scene, CamerasSeeTheCarDifferentlyAndOverviewSeesTheWholeLoop) {
  GlContext context(160, 120, AntiAliasing{1, 1});
  Scene scene{sim::VehicleParams{}};
  scene.set_road(circle_road());
  CarPose car;
  car.x_m = 100.0;
  car.yaw_rad = std::numbers::pi / 2;
  std::vector<cv::Mat> frames;
  for (const Camera camera : {Camera::kChase, Camera::kTop, Camera::kOverview}) {
    const std::uint8_t* pixels = scene.draw(context, {&car, 1}, camera);
    cv::Mat bgr(120, 160, CV_8UC3);
    rgba_to_bgr(pixels, 160, 120, bgr);
    frames.push_back(bgr.clone());
  }
  EXPECT_GT(cv::norm(frames[0], frames[1], cv::NORM_L1), 1e5);
  EXPECT_GT(cv::norm(frames[1], frames[2], cv::NORM_L1), 1e5);
  // From overhead the whole 200 m loop fits: the image's centre (the circle's centre) is grass, and
  // the road crosses the image's middle row twice on each side of it.
  const cv::Vec3b middle = frames[2].at<cv::Vec3b>(60, 80);
  EXPECT_GT(middle[1], middle[2] + 20) << middle;
  EXPECT_THAT([] { parse_camera("drone"); },
              testing::ThrowsMessage<RenderError>(testing::HasSubstr("chase, top")));
}

// The intersection's overview frames the crossing (the roads fill a good part of it), draws each
// vehicle's path in its colour (red, blue, yellow: car_colour 0 to 2), and a ring marks a collision.
TEST(Scene, IntersectionOverviewFramesTheCrossingWithThePathsAndAMarkedCollision) {
  sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/intersection.toml");
  const sim::IntersectionSetup setup = sim::load_intersection(config);
  GlContext context(320, 240, AntiAliasing{1, 1});
  Scene scene{sim::VehicleParams{}};
  scene.set_intersection(*setup.layout);
  auto frame = [&](std::span<const GroundRing> rings) {
    cv::Mat bgr(240, 320, CV_8UC3);
    rgba_to_bgr(scene.draw(context, {}, Camera::kOverview, 0, rings), 320, 240, bgr);
    return bgr.clone();
  };
  const cv::Mat plain = frame({});
  int asphalt = 0, red = 0, blue = 0, yellow = 0;
  for (int y = 0; y < plain.rows; ++y) {
    for (int x = 0; x < plain.cols; ++x) {
      const cv::Vec3b p = plain.at<cv::Vec3b>(y, x);  // B, G, R
      const int b = p[0], g = p[1], r = p[2];
      if (std::max({b, g, r}) - std::min({b, g, r}) < 12 && r < 110) ++asphalt;  // grey, dark
      if (r > g + 60 && r > b + 60) ++red;
      if (b > r + 60 && b > g + 20) ++blue;
      if (r > b + 60 && g > b + 60) ++yellow;
    }
  }
  const int pixels = plain.rows * plain.cols;
  EXPECT_GT(asphalt, pixels / 8);
  // The scale: the 7 m road at the frame's left edge is over 19 pixels wide (24 as framed: 6.9 pixels per
  // metre at 640 x 480 is 3.4 at 320 x 240).
  int road = 0;
  for (int y = 0; y < plain.rows; ++y) {
    const cv::Vec3b p = plain.at<cv::Vec3b>(y, 3);
    road += p[1] > p[2] + 20 ? 0 : 1;  // not grass
  }
  EXPECT_GT(road, 19);
  EXPECT_GT(red, 100);
  EXPECT_GT(blue, 100);
  EXPECT_GT(yellow, 100);
  // A collision ring at the crossing of paths 1 and 2 changes the frame there and only around it.
  const GroundRing ring{1.75, -1.75, 6.0};
  const cv::Mat ringed = frame({&ring, 1});
  cv::Mat diff;
  cv::absdiff(plain, ringed, diff);
  cv::cvtColor(diff, diff, cv::COLOR_BGR2GRAY);
  std::vector<cv::Point> changed;
  cv::findNonZero(diff > 30, changed);
  ASSERT_GT(changed.size(), 100u);
  const cv::Rect box = cv::boundingRect(changed);
  EXPECT_LT(box.width, plain.cols / 3);
  EXPECT_NEAR(box.x + 0.5 * box.width, 160.0, 25.0);  // the crossing is near the frame's centre
  EXPECT_NEAR(box.y + 0.5 * box.height, 120.0, 25.0);
}

const cv::Scalar kSky(219, 189, 158), kGrass(61, 117, 77);

TEST(VideoFile, WritesAFileThatReadsBackFrameForFrame) {
  const fs::path dir = temp_dir();
  const fs::path path = dir / "counting.mp4";
  {
    AsyncVideoFile video(path.string(), 30.0, 320, 240);
    for (int k = 0; k < 45; ++k) {
      cv::Mat& frame = video.next_frame();
      frame.setTo(cv::Scalar(0, 0, 0));
      frame(cv::Rect(0, 0, 320, 60)).setTo(kSky);  // the renderer's sky and grass, as BGR
      frame(cv::Rect(0, 180, 320, 60)).setTo(kGrass);
      cv::rectangle(frame, cv::Rect(5 * k, 100, 40, 40), cv::Scalar(255, 255, 255), cv::FILLED);  // moves
      video.submit();
    }
    video.close();
    EXPECT_EQ(video.frames(), 45);
    EXPECT_EQ(video.codec(), "avc1");  // Debian's OpenCV writes H.264 through FFmpeg and libx264
  }
  cv::VideoCapture capture(path.string(), cv::CAP_FFMPEG);
  ASSERT_TRUE(capture.isOpened());
  EXPECT_EQ(static_cast<int>(capture.get(cv::CAP_PROP_FRAME_WIDTH)), 320);
  EXPECT_EQ(static_cast<int>(capture.get(cv::CAP_PROP_FRAME_HEIGHT)), 240);
  int frames = 0;
  cv::Mat frame, first, last;
  while (capture.read(frame)) {
    if (frames == 0) first = frame.clone();
    last = frame.clone();
    ++frames;
  }
  EXPECT_EQ(frames, 45);
  ASSERT_FALSE(first.empty());
  EXPECT_GT(cv::norm(first, last, cv::NORM_L1), 1e5);  // the content changes
  // The square is where it was drawn in the last frame (lossy, so roughly).
  EXPECT_GT(last.at<cv::Vec3b>(120, 5 * 44 + 20)[1], 200);
  EXPECT_LT(last.at<cv::Vec3b>(120, 10)[1], 50);
  // Colours survive the trip through YUV 4:2:0 and back (BT.601, as players assume for video of
  // this size): flat areas within a few levels per channel.
  for (const auto& [row, colour] : {std::pair{30, kSky}, std::pair{210, kGrass}}) {
    const cv::Vec3b got = last.at<cv::Vec3b>(row, 160);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], colour[c], 4) << "row " << row << " BGR " << got;
  }
  fs::remove_all(dir);
}

TEST(VideoFile, AWrongFrameOrAnUnopenableFileIsAClearError) {
  EXPECT_THAT([] { VideoFile("/nonexistent/folder/x.mp4", 30.0, 64, 64); },
              testing::ThrowsMessage<RenderError>(testing::AllOf(
                  testing::HasSubstr("/nonexistent/folder/x.mp4"), testing::HasSubstr("avc1 through libx264"),
                  testing::HasSubstr("mp4v through OpenCV"), testing::HasSubstr("MJPG"))));
  EXPECT_THAT([] { VideoFile("/tmp/x.mkv", 30.0, 64, 64); },
              testing::ThrowsMessage<RenderError>(testing::HasSubstr(".mp4 or .avi")));
  // OpenCV's writer would crop an odd size without a word.
  EXPECT_THAT([] { VideoFile("/tmp/odd.avi", 30.0, 65, 48); },
              testing::ThrowsMessage<RenderError>(testing::HasSubstr("must be even")));
  const fs::path dir = temp_dir();
  VideoFile video((dir / "small.avi").string(), 10.0, 64, 48);
  EXPECT_EQ(video.codec(), "MJPG");
  const cv::Mat wrong(40, 64, CV_8UC3, cv::Scalar(0, 0, 0));
  EXPECT_THAT([&] { video.write(wrong); },
              testing::ThrowsMessage<RenderError>(testing::HasSubstr("64 x 40")));
  video.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(10, 20, 30)));
  video.close();
  EXPECT_GT(fs::file_size(dir / "small.avi"), 0u);
  fs::remove_all(dir);
}

// The files in `dir`, sorted.
std::vector<std::string> files_in(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// Frames of noise: JPEG and H.264 cannot compress them, so a few fill a small file-size limit.
void write_noise(VideoFile& video, int frames) {
  cv::Mat frame(240, 320, CV_8UC3);
  for (int k = 0; k < frames; ++k) {
    cv::randu(frame, cv::Scalar::all(0), cv::Scalar::all(255));
    video.write(frame);
  }
}

// A full disk, as RLIMIT_FSIZE makes writes beyond a size fail (SIGXFSZ ignored, so write() returns
// EFBIG); the limit and the signal are restored when it goes.
struct FileSizeLimit {
  explicit FileSizeLimit(rlim_t bytes) {
    getrlimit(RLIMIT_FSIZE, &saved);
    previous = std::signal(SIGXFSZ, SIG_IGN);
    rlimit limit = saved;
    limit.rlim_cur = bytes;
    setrlimit(RLIMIT_FSIZE, &limit);
  }
  ~FileSizeLimit() {
    setrlimit(RLIMIT_FSIZE, &saved);
    std::signal(SIGXFSZ, previous);
  }
  rlimit saved{};
  void (*previous)(int) = nullptr;
};

TEST(VideoFile, AVideoIsWholeOrAbsent) {
  const fs::path dir = temp_dir();
  {  // destroyed without close(), as when rendering fails: no file, finished or not
    VideoFile video((dir / "abandoned.mp4").string(), 10.0, 320, 240);
    write_noise(video, 3);
    EXPECT_EQ(files_in(dir).size(), 1u);  // the partial file, under its own name
    EXPECT_THAT(files_in(dir)[0], testing::StartsWith("abandoned.part-"));
  }
  EXPECT_TRUE(files_in(dir).empty());
  // A full disk: OpenCV's Motion JPEG writer says nothing, and close() finds the missing frames;
  // kerb's own H.264 writer fails at the frame that does not fit. Either way no file is left.
  for (const char* name : {"full.avi", "full.mp4"}) {
    {
      VideoFile video((dir / name).string(), 10.0, 320, 240);
      const FileSizeLimit full(100 * 1024);
      EXPECT_THAT(
          [&] {
            write_noise(video, 40);
            video.close();
          },
          testing::ThrowsMessage<RenderError>(testing::AllOf(
              testing::HasSubstr(name), testing::HasSubstr(fs::path(name).extension() == ".avi"
                                                               ? "of its 40 frames (is the disk full?)"
                                                               : "File too large"))));
    }
    EXPECT_TRUE(files_in(dir).empty()) << name << ": " << testing::PrintToString(files_in(dir));
  }
  {  // the same 40 frames with room: the whole file, under its name only
    VideoFile video((dir / "whole.avi").string(), 10.0, 320, 240);
    write_noise(video, 40);
    video.close();
    EXPECT_EQ(files_in(dir), std::vector<std::string>{"whole.avi"});
  }
  // A still that cannot be written leaves nothing either.
  {
    const FileSizeLimit full(1024);
    cv::Mat noise(240, 320, CV_8UC3);
    cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(255));
    EXPECT_THROW(write_png((dir / "still.png").string(), noise), RenderError);
  }
  EXPECT_EQ(files_in(dir), std::vector<std::string>{"whole.avi"});
  fs::remove_all(dir);
}

TEST(Episode, LaneKeepingVideoAndStillOfTheBaseline) {
  sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
  config.set_override("env.max_episode_steps=20");
  const sim::LaneKeepingSetup setup = sim::load_lane_keeping(config);
  const sim::LaneKeepingBaseline baseline;
  VideoSettings settings;
  settings.width = 320;
  settings.height = 240;
  settings.label = "baseline";
  const fs::path dir = temp_dir();
  const RenderSummary r = render_lane_keeping(
      setup, [&](double d, double e) { return baseline.steer_rad(d, e); }, 2, 1, settings,
      (dir / "episode.mp4").string(), (dir / "still.png").string());
  EXPECT_EQ(r.steps, 40);
  EXPECT_EQ(r.frames, 40 * settings.frames_per_step);
  const cv::Mat still = cv::imread((dir / "still.png").string());
  EXPECT_EQ(still.cols, 320);
  EXPECT_EQ(still.rows, 240);
  cv::VideoCapture capture(r.path, cv::CAP_FFMPEG);
  EXPECT_EQ(static_cast<long>(capture.get(cv::CAP_PROP_FRAME_COUNT)), r.frames);
  // The learners' grid: 4 cells of 160 x 120.
  const RenderSummary grid = render_lane_keeping_learners(
      setup, [&](double d, double e) { return baseline.steer_rad(d, e); }, 4, 1, settings,
      (dir / "grid.mp4").string());
  EXPECT_EQ(grid.steps, 4 * 20);
  EXPECT_EQ(grid.frames, 20 * settings.frames_per_step);
  fs::remove_all(dir);
}

// An intersection episode held at constant speed: the same control periods and so the same frames
// whether the policy decides every period or every fifth (env.action_repeat), in fewer steps.
TEST(Episode, IntersectionFramesFollowTheControlPeriodsWhateverTheActionRepeat) {
  sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/intersection.toml");
  sim::IntersectionSetup setup = sim::load_intersection(config);
  setup.env.action_repeat = 1;
  const sim::IntersectionPolicy constant_speed = [](std::span<const double>, const sim::IntersectionState&) {
    return std::array<double, sim::kIntersectionVehicles>{};
  };
  VideoSettings settings;
  settings.width = 160;
  settings.height = 120;
  settings.camera = Camera::kOverview;
  const fs::path dir = temp_dir();
  const RenderSummary every =
      render_intersection(setup, constant_speed, 1, 3, settings, (dir / "every.mp4").string(), "");
  setup.env.action_repeat = 5;
  const RenderSummary held = render_intersection(setup, constant_speed, 1, 3, settings,
                                                 (dir / "held.mp4").string(), (dir / "still.png").string());
  EXPECT_GT(every.steps, 10);
  EXPECT_EQ(held.steps, (every.steps + 4) / 5);
  EXPECT_EQ(held.frames, every.frames);
  // Frames per control period, and a collision held for kCollisionHoldSeconds (constant speed from this
  // start collides: the evaluation draws its start as the render does).
  const auto ev = studies::evaluate_intersection(setup, constant_speed, 1, 3);
  ASSERT_EQ(ev.collisions, 1);
  const long hold = std::lround(kCollisionHoldSeconds * settings.frames_per_step / setup.env.control_period_s);
  EXPECT_EQ(every.frames, every.steps * settings.frames_per_step + hold);
  EXPECT_TRUE(fs::exists(dir / "still.png"));
  fs::remove_all(dir);
}


// A shipped preset's task with `overrides` (KEY=VALUE).
std::unique_ptr<tasks::Task> shipped_task(const std::string& preset, const std::vector<std::string>& overrides = {}) {
  sim::Config config = sim::Config::load(tasks::preset_path(preset));
  for (const std::string& o : overrides) config.set_override(o);
  return tasks::load_task(config);
}

// `task`'s evaluation environment from the start of the first episode of a video of `seed`, driven by
// the task's baseline controller (as a video without a policy drives it) until `reached`.
std::unique_ptr<sim::Env> baseline_until(const tasks::Task& task, std::uint64_t seed,
                                         const std::function<bool(const sim::Env&)>& reached) {
  std::unique_ptr<sim::Env> env = task.make_env(1, 1);
  const sim::EnvSpec& spec = env->spec();
  std::vector<double> obs(spec.observation_dim()), act(spec.action_dim()), risk(spec.risk_dim());
  env->reset(sim::Rng(seed).next_u64(), obs);
  while (!reached(*env)) {
    task.expert_action(*env, obs, act);
    const sim::StepResult r = env->step(act, obs, risk);
    if (r.terminated || r.truncated) {
      ADD_FAILURE() << "the episode ended first";
      break;
    }
  }
  return env;
}

// A single frame of a state is the video's frame of that state (its still) but for the HUD's panel:
// every pixel below the panel is the same, for both tasks.
TEST(FrameRenderer, AStatesFrameIsTheVideosStillButForTheHud) {
  struct Case {
    std::string preset;
    std::vector<std::string> overrides;
    Camera camera;
    std::function<bool(const sim::Env&)> at_still;  // where render_task writes the still
  };
  const std::vector<Case> cases = {
      {"lane_keeping", {"env.max_episode_steps=30"}, Camera::kChase,
       [](const sim::Env& e) {  // the first episode's step max_episode_steps / 3
         return dynamic_cast<const sim::LaneKeepingEnv&>(e).info().episode_step == 10;
       }},
      {"intersection", {}, Camera::kOverview, [](const sim::Env& e) {  // the step reaching control period 20
         return dynamic_cast<const sim::IntersectionEnv&>(e).info().episode_step >= 20;
       }}};
  const fs::path dir = temp_dir();
  for (const Case& c : cases) {
    SCOPED_TRACE(c.preset);
    const std::unique_ptr<tasks::Task> task = shipped_task(c.preset, c.overrides);
    VideoSettings video;
    video.width = 320;
    video.height = 240;
    video.camera = c.camera;
    const std::string still_png = (dir / (c.preset + ".png")).string();
    render_task(*task, nullptr, 1, 6, video, (dir / (c.preset + ".mp4")).string(), still_png);
    const cv::Mat still = cv::imread(still_png);
    ASSERT_EQ(still.size(), cv::Size(320, 240));

    const std::unique_ptr<sim::Env> env = baseline_until(*task, 6, c.at_still);
    if (const auto* lane = dynamic_cast<const sim::LaneKeepingEnv*>(env.get())) {
      ASSERT_FALSE(lane->info().departed);  // a departure step is drawn where the car left the lane
    }
    FrameRenderer renderer(*task, {c.camera, 320, 240, video.anti_aliasing});
    std::vector<std::uint8_t> rgb(320 * 240 * 3);
    renderer.draw_rgb(*env, rgb);
    cv::Mat frame;
    cv::cvtColor(cv::Mat(240, 320, CV_8UC3, rgb.data()), frame, cv::COLOR_RGB2BGR);
    cv::Mat differs;
    cv::cvtColor(cv::abs(frame - still) + cv::abs(still - frame), differs, cv::COLOR_BGR2GRAY);
    const cv::Rect changed = cv::boundingRect(differs);
    // The panel of the HUD's 4 lines at 240 rows: 4 x 15 + 10 rows (draw_hud).
    EXPECT_GT(changed.area(), 0);
    EXPECT_EQ(changed.y, 0);
    EXPECT_LE(changed.y + changed.height, 70);
  }
  fs::remove_all(dir);
}

// Renderers draw in contexts of their own, made on the first frame: interleaved with another
// renderer and with a context released and made anew, the same state gives the same frame.
TEST(FrameRenderer, MakesItsContextOnTheFirstFrameAndDrawsTheSameBesideOthers) {
  const std::unique_ptr<tasks::Task> lane = shipped_task("lane_keeping");
  const std::unique_ptr<tasks::Task> crossing = shipped_task("intersection");
  const FrameSettings small{Camera::kChase, 96, 64, {1, 1}};
  FrameRenderer a(*lane, small), b(*crossing, {Camera::kTop, 80, 48, {}});
  EXPECT_FALSE(a.has_context());
  const auto env = lane->make_env(1, 1);
  std::vector<double> obs(2);
  env->reset(3, obs);
  std::vector<std::uint8_t> first(96 * 64 * 3), again(first.size()), other(80 * 48 * 3);
  a.draw_rgb(*env, first);
  EXPECT_TRUE(a.has_context());
  const auto crossing_env = crossing->make_env(1, 1);
  std::vector<double> crossing_obs(crossing_env->spec().observation_dim());
  crossing_env->reset(3, crossing_obs);
  b.draw_rgb(*crossing_env, other);
  a.draw_rgb(*env, again);
  EXPECT_EQ(first, again);
  a.release_context();
  EXPECT_FALSE(a.has_context());
  std::fill(again.begin(), again.end(), 0);
  a.draw_rgb(*env, again);
  EXPECT_EQ(first, again);
  const double act = 0.1;
  std::vector<double> risk(env->spec().risk_dim());
  for (int k = 0; k < 10; ++k) env->step({&act, 1}, obs, risk);
  a.draw_rgb(*env, again);
  EXPECT_NE(first, again);  // the car moved on
  EXPECT_THROW(a.draw_rgb(*env, other), std::invalid_argument);  // another size
  EXPECT_THROW(FrameRenderer(*lane, {Camera::kChase, 8, 480, {}}), RenderError);
  EXPECT_THROW(FrameRenderer(*lane, {Camera::kChase, 640, 480, {4, 2.0}}), RenderError);
}

}  // namespace
}  // namespace kerb::render
