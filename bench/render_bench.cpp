// Frames per second of the headless renderer on the shipped lane-keeping scene (the loop, a car,
// the HUD, default anti-aliasing), for drawing alone, for drawing plus H.264 encoding on the
// encoder's own thread, and for encoding alone (kerb's writer against OpenCV's). Args of the first
// two: width, height, anti-aliasing (0 none, 20 2 x 2 supersampling, 4 4 x multisampling).
// cpu_ms_per_frame is the whole process's CPU time per frame, every thread included.
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <cmath>
#include <filesystem>
#include <opencv2/videoio.hpp>
#include <vector>

#include "kerb/render/scene.hpp"
#include "kerb/render/video.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/lane_keeping.hpp"

namespace {

const kerb::sim::LaneKeepingSetup& setup() {
  static const kerb::sim::LaneKeepingSetup s = [] {
    kerb::sim::Config config =
        kerb::sim::Config::load(kerb::sim::assets_dir() + "/presets/lane_keeping.toml");
    return kerb::sim::load_lane_keeping(config);
  }();
  return s;
}

// The car drives along the loop's centre line, one road sample step per frame (50 km/h at 30 fps).
kerb::render::CarPose car_at(long frame) {
  const kerb::sim::CentreSample c = setup().road->at(0.463 * static_cast<double>(frame));
  kerb::render::CarPose p;
  p.x_m = c.x_m;
  p.y_m = c.y_m;
  p.yaw_rad = c.heading_rad;
  p.steer_rad = 0.02 * std::sin(0.1 * static_cast<double>(frame));
  return p;
}

// Arg 0: none; 4: 4 x multisampling; 20: 2 x 2 supersampling (the default). (1.5 x supersampling
// was slower than 2 x here: OpenCV's area filter is fast only for whole factors.)
kerb::render::AntiAliasing anti_aliasing(std::int64_t mode) {
  return {mode == 4 ? 4 : 1, mode >= 10 ? static_cast<double>(mode) / 10.0 : 1.0};
}

// CPU seconds of the whole process so far (every thread: the caller, llvmpipe's rasterizer threads,
// the encoder's threads). Per frame it is the cost that parallelism cannot hide on a busy machine.
double process_cpu_s() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const auto seconds = [](const timeval& t) {
    return static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec);
  };
  return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

const std::vector<std::string> kHud{"PCPO  epoch 100  episode 1", "t  12.3 s  step 123  50 km/h",
                                    "d +0.012 m  e -0.004 rad  steer +0.031 rad",
                                    "reward -0.002  return -0.81  risk 0"};

void BM_RenderFrame(benchmark::State& state) {
  const int w = static_cast<int>(state.range(0)), h = static_cast<int>(state.range(1));
  kerb::render::GlContext context(w, h, anti_aliasing(state.range(2)));
  kerb::render::Scene scene(setup().vehicle);
  scene.set_road(*setup().road);
  cv::Mat frame(h, w, CV_8UC3);
  long k = 0;
  const double cpu0 = process_cpu_s();
  for (auto _ : state) {
    const kerb::render::CarPose car = car_at(k++);
    const std::uint8_t* pixels = scene.draw(context, {&car, 1}, kerb::render::Camera::kChase);
    kerb::render::rgba_to_bgr(pixels, w, h, frame);
    kerb::render::draw_hud(frame, kHud);
    benchmark::DoNotOptimize(frame.data);
  }
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["cpu_ms_per_frame"] =
      1e3 * (process_cpu_s() - cpu0) / static_cast<double>(state.iterations());
  state.counters["static_vertices"] = static_cast<double>(scene.static_vertex_count());
}
BENCHMARK(BM_RenderFrame)
    ->Args({640, 480, 20})
    ->Args({640, 480, 0})
    ->Args({640, 480, 4})
    ->Args({1280, 720, 20})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

void BM_RenderAndEncode(benchmark::State& state) {
  const int w = static_cast<int>(state.range(0)), h = static_cast<int>(state.range(1));
  kerb::render::GlContext context(w, h, anti_aliasing(state.range(2)));
  kerb::render::Scene scene(setup().vehicle);
  scene.set_road(*setup().road);
  const std::string path = (std::filesystem::temp_directory_path() / "kerb_bench_render.mp4").string();
  long frames = 0;
  const double cpu0 = process_cpu_s();
  {
    kerb::render::AsyncVideoFile video(path, 30.0, w, h);
    for (auto _ : state) {
      const kerb::render::CarPose car = car_at(frames++);
      const std::uint8_t* pixels = scene.draw(context, {&car, 1}, kerb::render::Camera::kChase);
      cv::Mat& frame = video.next_frame();
      kerb::render::rgba_to_bgr(pixels, w, h, frame);
      kerb::render::draw_hud(frame, kHud);
      video.submit();
    }
    video.close();  // after the timed loop: the last few queued frames are not counted
  }
  std::filesystem::remove(path);
  state.counters["cpu_ms_per_frame"] = 1e3 * (process_cpu_s() - cpu0) / static_cast<double>(frames);
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RenderAndEncode)
    ->Args({640, 480, 20})
    ->Args({640, 480, 0})
    ->Args({1280, 720, 20})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// Encoding alone, on 90 frames of the shipped scene drawn beforehand (3 s of the chase view, cycled):
// Arg 0 is kerb's VideoFile (H.264 through libx264 at preset veryfast), arg 1 OpenCV's VideoWriter
// with avc1 (the same libx264 at its default preset, medium), the writer kerb used before.
void BM_Encode(benchmark::State& state) {
  constexpr int w = 640, h = 480;
  std::vector<cv::Mat> frames;
  {
    kerb::render::GlContext context(w, h);
    kerb::render::Scene scene(setup().vehicle);
    scene.set_road(*setup().road);
    for (long k = 0; k < 90; ++k) {
      const kerb::render::CarPose car = car_at(k);
      cv::Mat frame(h, w, CV_8UC3);
      kerb::render::rgba_to_bgr(scene.draw(context, {&car, 1}, kerb::render::Camera::kChase), w, h, frame);
      kerb::render::draw_hud(frame, kHud);
      frames.push_back(frame);
    }
  }
  const std::string path = (std::filesystem::temp_directory_path() / "kerb_bench_encode.mp4").string();
  long written = 0;
  const double cpu0 = process_cpu_s();
  if (state.range(0) == 0) {
    kerb::render::VideoFile video(path, 30.0, w, h);
    for (auto _ : state) video.write(frames[static_cast<std::size_t>(written++ % 90)]);
    video.close();
  } else {
    cv::VideoWriter video(path, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('a', 'v', 'c', '1'), 30.0,
                          cv::Size(w, h));
    if (!video.isOpened()) {
      state.SkipWithError("OpenCV's avc1 writer does not open");
      return;
    }
    for (auto _ : state) video.write(frames[static_cast<std::size_t>(written++ % 90)]);
    video.release();
  }
  state.counters["cpu_ms_per_frame"] = 1e3 * (process_cpu_s() - cpu0) / static_cast<double>(written);
  state.counters["bytes_per_frame"] =
      static_cast<double>(std::filesystem::file_size(path)) / static_cast<double>(written);
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(written), benchmark::Counter::kIsRate);
  std::filesystem::remove(path);
}
BENCHMARK(BM_Encode)->Arg(0)->Arg(1)->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace
