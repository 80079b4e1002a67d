// Frames to files: the HUD drawn with OpenCV, still PNGs, and video files (H.264 through FFmpeg's
// libx264, the fallback codecs through OpenCV's VideoWriter), with encoding on a thread of its own.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <opencv2/core.hpp>
#include <string>
#include <thread>
#include <vector>

#include "kerb/render/gl_context.hpp"

namespace kerb::render {

/// Copies a context's RGBA frame (top row first) into `bgr` (8-bit, 3 channels, the frame's size;
/// a region of a larger image works too, e.g. one cell of a grid).
void rgba_to_bgr(const std::uint8_t* rgba, int width, int height, cv::Mat& bgr);

/// Draws `lines` of text top-left on a translucent panel, scaled to the frame's height.
void draw_hud(cv::Mat& bgr, const std::vector<std::string>& lines);

/// Writes a PNG, whole or not at all (under a temporary name, renamed when complete); throws
/// RenderError naming the file when it cannot.
void write_png(const std::string& path, const cv::Mat& bgr);

/// A video file. ".mp4" tries H.264 (avc1) through FFmpeg's libx264 at preset "veryfast" and CRF 23,
/// then through OpenCV's VideoWriter (preset "medium", half the speed), then MPEG-4 part 2 (mp4v) in
/// .mp4, then Motion JPEG in an .avi beside it; ".avi" takes Motion JPEG. The width and height must
/// be even. Every frame's size and type are checked (OpenCV would drop a mismatched frame silently).
/// The video is written under a temporary name beside the file (NAME.part-PID.EXT) and renamed at
/// close() once every frame is known to be in it; a VideoFile destroyed without a successful close()
/// leaves no file.
class VideoFile {
 public:
  /// Opens `path` for frames of width x height at `fps`; throws RenderError naming the file and
  /// every codec tried (with the reason libx264 gave) when none opens.
  VideoFile(const std::string& path, double fps, int width, int height);
  ~VideoFile();
  VideoFile(const VideoFile&) = delete;
  VideoFile& operator=(const VideoFile&) = delete;

  /// Appends a frame (8-bit BGR, the file's size); throws RenderError otherwise.
  void write(const cv::Mat& bgr);
  /// Finishes the file and gives it its name (idempotent); throws RenderError, and removes the
  /// unfinished file, when a write failed or the file lacks frames.
  void close();
  /// Stops writing and removes the unfinished file (what the destructor does without close()).
  void abandon() noexcept;

  /// The file written (differs from the requested path after the .avi fallback).
  const std::string& path() const { return path_; }
  /// The codec in use: "avc1", "mp4v" or "MJPG".
  const std::string& codec() const { return codec_; }
  /// Frames written.
  long frames() const { return frames_; }

 private:
  struct Impl;
  Impl* impl_ = nullptr;
  std::string path_, codec_;
  std::string partial_;  ///< the file being written until close() renames it; empty after
  int width_ = 0, height_ = 0;
  long frames_ = 0;
};

/// A VideoFile fed from a thread of its own, so that rendering and encoding (both on the CPU with
/// llvmpipe and x264) overlap. Frames go through a fixed ring of `depth` images: no allocation per
/// frame once it is full.
class AsyncVideoFile {
 public:
  /// Opens the file (see VideoFile) and starts the encoding thread.
  AsyncVideoFile(const std::string& path, double fps, int width, int height, int depth = 4);
  /// Without a successful close(): stops the encoder and removes the unfinished file; never throws.
  ~AsyncVideoFile();
  AsyncVideoFile(const AsyncVideoFile&) = delete;
  AsyncVideoFile& operator=(const AsyncVideoFile&) = delete;

  /// An image to draw the next frame into (waits while every slot is still being encoded).
  cv::Mat& next_frame();
  /// Queues the image next_frame() returned.
  void submit();
  /// Encodes what is queued and finishes the file; rethrows an encoding error.
  void close();

  /// The file written.
  const std::string& path() const { return file_.path(); }
  /// The codec in use.
  const std::string& codec() const { return file_.codec(); }
  /// Frames written so far.
  long frames() const { return file_.frames(); }

 private:
  void run();
  VideoFile file_;
  std::vector<cv::Mat> slots_;
  std::deque<std::size_t> free_, queued_;
  std::size_t current_ = 0;
  bool have_current_ = false, closing_ = false, closed_ = false;
  std::string error_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::thread worker_;
};

}  // namespace kerb::render
