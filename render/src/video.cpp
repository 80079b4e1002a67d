#include "kerb/render/video.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

namespace kerb::render {

namespace fs = std::filesystem;

void rgba_to_bgr(const std::uint8_t* rgba, int width, int height, cv::Mat& bgr) {
  if (bgr.cols != width || bgr.rows != height || bgr.type() != CV_8UC3) {
    throw RenderError(fmt::format("render: a {} x {} frame does not fit a {} x {} image of type {}", width,
                                  height, bgr.cols, bgr.rows, bgr.type()));
  }
  const cv::Mat source(height, width, CV_8UC4, const_cast<std::uint8_t*>(rgba));
  cv::cvtColor(source, bgr, cv::COLOR_RGBA2BGR);
}

void draw_hud(cv::Mat& bgr, const std::vector<std::string>& lines) {
  if (lines.empty()) return;
  const double scale = std::max(0.35, bgr.rows / 900.0);
  const int thickness = scale > 0.7 ? 2 : 1;
  const int line_height = static_cast<int>(std::lround(30.0 * scale)) + 4;
  int width = 0;
  for (const auto& line : lines) {
    int baseline = 0;
    width =
        std::max(width, cv::getTextSize(line, cv::FONT_HERSHEY_SIMPLEX, scale, thickness, &baseline).width);
  }
  const cv::Rect panel(0, 0, std::min(bgr.cols, width + 16),
                       std::min(bgr.rows, line_height * static_cast<int>(lines.size()) + 10));
  cv::Mat region = bgr(panel);
  region.convertTo(region, -1, 0.45, 0.0);  // darken: a translucent panel
  for (std::size_t i = 0; i < lines.size(); ++i) {
    cv::putText(bgr, lines[i], {8, 6 + line_height * static_cast<int>(i + 1) - line_height / 4},
                cv::FONT_HERSHEY_SIMPLEX, scale, {255, 255, 255}, thickness, cv::LINE_AA);
  }
}

void write_png(const std::string& path, const cv::Mat& bgr) {
  bool ok = false;
  try {
    ok = cv::imwrite(path, bgr);
  } catch (const cv::Exception& e) {
    throw RenderError(fmt::format("'{}': cannot write the PNG ({})", path, e.what()));
  }
  if (!ok) throw RenderError(fmt::format("'{}': cannot write the PNG", path));
}

struct VideoFile::Impl {
  cv::VideoWriter writer;
};

VideoFile::VideoFile(const std::string& path, double fps, int width, int height)
    : impl_(new Impl), width_(width), height_(height) {
  const fs::path requested(path);
  const std::string extension = requested.extension().string();
  std::vector<std::pair<std::string, fs::path>> tries;
  if (extension == ".mp4") {
    tries = {
        {"avc1", requested}, {"mp4v", requested}, {"MJPG", fs::path(requested).replace_extension(".avi")}};
  } else if (extension == ".avi") {
    tries = {{"MJPG", requested}};
  } else {
    delete impl_;
    throw RenderError(fmt::format("'{}': a video file must end in .mp4 or .avi", path));
  }
  if (!(fps > 0.0) || width < 16 || height < 16) {
    delete impl_;
    throw RenderError(fmt::format("'{}': bad video format ({} x {} at {} fps)", path, width, height, fps));
  }
  std::string tried;
  for (const auto& [codec, file] : tries) {
    const int fourcc = cv::VideoWriter::fourcc(codec[0], codec[1], codec[2], codec[3]);
    try {
      impl_->writer.open(file.string(), cv::CAP_FFMPEG, fourcc, fps, cv::Size(width, height), true);
    } catch (const cv::Exception&) {
    }
    if (impl_->writer.isOpened()) {
      path_ = file.string();
      codec_ = codec;
      return;
    }
    tried += fmt::format("{}{} in {}", tried.empty() ? "" : ", ", codec, file.string());
  }
  delete impl_;
  impl_ = nullptr;
  throw RenderError(
      fmt::format("'{}': no video writer opens ({} tried; is the folder writable, and OpenCV "
                  "built with FFmpeg?)",
                  path, tried));
}

VideoFile::~VideoFile() {
  try {
    close();
  } catch (...) {
  }
  delete impl_;
}

void VideoFile::write(const cv::Mat& bgr) {
  if (!impl_ || !impl_->writer.isOpened()) throw RenderError(fmt::format("'{}': the video is closed", path_));
  if (bgr.cols != width_ || bgr.rows != height_ || bgr.type() != CV_8UC3) {
    throw RenderError(fmt::format("'{}': frame {} is {} x {} (type {}), the video is {} x {} BGR", path_,
                                  frames_, bgr.cols, bgr.rows, bgr.type(), width_, height_));
  }
  impl_->writer.write(bgr);
  ++frames_;
}

void VideoFile::close() {
  if (!impl_ || !impl_->writer.isOpened()) return;
  impl_->writer.release();
  std::error_code ec;
  if (!fs::exists(path_, ec) || fs::file_size(path_, ec) == 0) {
    throw RenderError(fmt::format("'{}': the video file is missing or empty after closing", path_));
  }
}

AsyncVideoFile::AsyncVideoFile(const std::string& path, double fps, int width, int height, int depth)
    : file_(path, fps, width, height) {
  depth = std::max(depth, 2);
  for (int i = 0; i < depth; ++i) {
    slots_.emplace_back(height, width, CV_8UC3, cv::Scalar(0, 0, 0));
    free_.push_back(static_cast<std::size_t>(i));
  }
  worker_ = std::thread([this] { run(); });
}

AsyncVideoFile::~AsyncVideoFile() {
  try {
    close();
  } catch (...) {
  }
}

cv::Mat& AsyncVideoFile::next_frame() {
  std::unique_lock lock(mutex_);
  if (closed_) throw RenderError(fmt::format("'{}': the video is closed", file_.path()));
  if (!have_current_) {
    changed_.wait(lock, [&] { return !free_.empty() || !error_.empty(); });
    if (!error_.empty()) throw RenderError(error_);
    current_ = free_.front();
    free_.pop_front();
    have_current_ = true;
  }
  return slots_[current_];
}

void AsyncVideoFile::submit() {
  std::lock_guard lock(mutex_);
  if (!have_current_) throw RenderError("render: submit() without next_frame()");
  queued_.push_back(current_);
  have_current_ = false;
  changed_.notify_all();
}

void AsyncVideoFile::run() {
  for (;;) {
    std::size_t slot = 0;
    {
      std::unique_lock lock(mutex_);
      changed_.wait(lock, [&] { return !queued_.empty() || closing_; });
      if (queued_.empty()) return;  // closing and drained
      slot = queued_.front();
      queued_.pop_front();
    }
    try {
      file_.write(slots_[slot]);
    } catch (const std::exception& e) {
      std::lock_guard lock(mutex_);
      error_ = e.what();
      queued_.clear();
      closing_ = true;
      changed_.notify_all();
      return;
    }
    std::lock_guard lock(mutex_);
    free_.push_back(slot);
    changed_.notify_all();
  }
}

void AsyncVideoFile::close() {
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    closed_ = true;
    closing_ = true;
    changed_.notify_all();
  }
  if (worker_.joinable()) worker_.join();
  if (!error_.empty()) throw RenderError(error_);
  file_.close();
}

}  // namespace kerb::render
