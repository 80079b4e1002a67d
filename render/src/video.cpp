#include "kerb/render/video.hpp"

#include <fmt/format.h>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/log.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

namespace kerb::render {

namespace fs = std::filesystem;

namespace {

// Where a video or still is written until it is complete: beside the file, with its extension (the
// container and the image format follow it), renamed to the file's name once complete.
fs::path partial_path(const fs::path& final_path) {
  return final_path.parent_path() /
         (final_path.stem().string() + ".part-" + std::to_string(::getpid()) + final_path.extension().string());
}

std::string av_error(int code) {
  char text[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(code, text, sizeof text);
  return text;
}

// H.264 in an .mp4 through FFmpeg's libraries and libx264, with the encoder's speed chosen here.
// OpenCV 4.6's VideoWriter opens libx264 with its default preset (medium) and passes none of
// OPENCV_FFMPEG_WRITER_OPTIONS to the encoder (cap_ffmpeg_impl.hpp calls avcodec_open2 with no
// options), which costs twice the CPU of "veryfast" for frames of flat-shaded scenes and larger files
// (BM_Encode in bench/render_bench.cpp). The muxing follows FFmpeg's doc/examples/muxing.c.
class H264File {
 public:
  H264File(const std::string& path, double fps, int width, int height) : path_(path) {
    try {
      open(fps, width, height);
    } catch (...) {
      release();
      if (created_) {
        std::error_code ec;
        fs::remove(path_, ec);  // no half-written file is left behind
      }
      throw;
    }
  }

  ~H264File() { release(); }
  H264File(const H264File&) = delete;
  H264File& operator=(const H264File&) = delete;

  // Encodes one BGR frame of the file's size.
  void write(const cv::Mat& bgr) {
    check(av_frame_make_writable(frame_), "frame buffer");
    const std::uint8_t* source[1] = {bgr.data};
    const int stride[1] = {static_cast<int>(bgr.step[0])};
    sws_scale(scaler_, source, stride, 0, bgr.rows, frame_->data, frame_->linesize);
    frame_->pts = next_pts_++;
    check(avcodec_send_frame(context_, frame_), "libx264 refused a frame");
    drain();
  }

  // Flushes the encoder's delayed frames and writes the index; the file is complete afterwards.
  void close() {
    check(avcodec_send_frame(context_, nullptr), "libx264 did not flush");
    drain();
    check(av_write_trailer(format_), "cannot write the index");
    check(avio_closep(&format_->pb), "cannot close the file");
  }

 private:
  void open(double fps, int width, int height) {
    check(avformat_alloc_output_context2(&format_, nullptr, "mp4", path_.c_str()), "no mp4 muxer");
    av_log_set_level(AV_LOG_ERROR);  // as OpenCV sets it: no encoder statistics on stderr
    const AVCodec* codec = avcodec_find_encoder_by_name("libx264");
    if (!codec) fail("FFmpeg has no libx264 encoder");
    stream_ = avformat_new_stream(format_, nullptr);
    context_ = avcodec_alloc_context3(codec);
    frame_ = av_frame_alloc();
    packet_ = av_packet_alloc();
    if (!stream_ || !context_ || !frame_ || !packet_) fail("out of memory");
    context_->width = width;
    context_->height = height;
    context_->framerate = av_d2q(fps, 100000);
    context_->time_base = av_inv_q(context_->framerate);
    context_->pix_fmt = AV_PIX_FMT_YUV420P;
    context_->gop_size = -1;  // x264's own keyframe interval, as OpenCV leaves it
    if (format_->oformat->flags & AVFMT_GLOBALHEADER) context_->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    AVDictionary* options = nullptr;
    av_dict_set(&options, "preset", "veryfast", 0);
    av_dict_set(&options, "crf", "23", 0);  // x264's default quality, as OpenCV sets it
    // One thread, the writer's own: the renderer keeps the other core busy, and x264's frame threads
    // (three on two cores) only added synchronization: 20% fewer frames per second drawn and encoded
    // (BM_RenderAndEncode, five interleaved runs each).
    av_dict_set(&options, "threads", "1", 0);
    const int opened = avcodec_open2(context_, codec, &options);
    av_dict_free(&options);
    check(opened, "libx264 does not open");
    check(avcodec_parameters_from_context(stream_->codecpar, context_), "stream parameters");
    stream_->time_base = context_->time_base;
    frame_->format = context_->pix_fmt;
    frame_->width = width;
    frame_->height = height;
    check(av_frame_get_buffer(frame_, 0), "frame buffer");
    scaler_ = sws_getContext(width, height, AV_PIX_FMT_BGR24, width, height, AV_PIX_FMT_YUV420P, SWS_BILINEAR,
                             nullptr, nullptr, nullptr);
    if (!scaler_) fail("no BGR to YUV 4:2:0 conversion");
    check(avio_open(&format_->pb, path_.c_str(), AVIO_FLAG_WRITE), "cannot create the file");
    created_ = true;
    check(avformat_write_header(format_, nullptr), "cannot write the header");
  }

  void release() {
    if (format_ && format_->pb) avio_closep(&format_->pb);
    sws_freeContext(scaler_);
    scaler_ = nullptr;
    av_packet_free(&packet_);
    av_frame_free(&frame_);
    avcodec_free_context(&context_);
    avformat_free_context(format_);
    format_ = nullptr;
  }

  [[noreturn]] void fail(const std::string& why) const { throw RenderError(why); }
  void check(int code, const char* what) const {
    if (code < 0) fail(fmt::format("{} ({})", what, av_error(code)));
  }
  void drain() {
    for (;;) {
      const int received = avcodec_receive_packet(context_, packet_);
      if (received == AVERROR(EAGAIN) || received == AVERROR_EOF) return;
      check(received, "libx264 failed");
      av_packet_rescale_ts(packet_, context_->time_base, stream_->time_base);
      packet_->stream_index = stream_->index;
      const int written = av_interleaved_write_frame(format_, packet_);  // takes the packet's data
      check(written, "cannot write a frame");
    }
  }

  std::string path_;
  AVFormatContext* format_ = nullptr;
  AVStream* stream_ = nullptr;
  AVCodecContext* context_ = nullptr;
  AVFrame* frame_ = nullptr;
  AVPacket* packet_ = nullptr;
  SwsContext* scaler_ = nullptr;
  std::int64_t next_pts_ = 0;
  bool created_ = false;
};

}  // namespace

void rgba_to_bgr(const std::uint8_t* rgba, int width, int height, cv::Mat& bgr) {
  if (bgr.cols != width || bgr.rows != height || bgr.type() != CV_8UC3) {
    throw RenderError(fmt::format("render: a {} x {} frame does not fit a {} x {} image of type {}", width,
                                  height, bgr.cols, bgr.rows, bgr.type()));
  }
  // A plain loop, not cv::cvtColor: no thread pool competing with the renderer and the encoder.
  for (int y = 0; y < height; ++y) {
    const std::uint8_t* s = rgba + static_cast<std::size_t>(y) * width * 4;
    std::uint8_t* d = bgr.ptr<std::uint8_t>(y);
    for (int x = 0; x < width; ++x, s += 4, d += 3) {
      d[0] = s[2];
      d[1] = s[1];
      d[2] = s[0];
    }
  }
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
  const fs::path partial = partial_path(path);
  std::string error;
  try {
    if (!cv::imwrite(partial.string(), bgr)) error = "cannot write the PNG";
  } catch (const cv::Exception& e) {
    error = fmt::format("cannot write the PNG ({})", e.what());
  }
  std::error_code ec;
  if (error.empty()) {
    fs::rename(partial, path, ec);  // atomic: the PNG is whole or absent
    if (ec) error = fmt::format("cannot write the PNG ({})", ec.message());
  }
  if (!error.empty()) {
    fs::remove(partial, ec);
    throw RenderError(fmt::format("'{}': {}", path, error));
  }
}

struct VideoFile::Impl {
  std::unique_ptr<H264File> h264;  // H.264 through libx264 directly, or else
  cv::VideoWriter writer;          // OpenCV's writer
  bool is_open() const { return h264 || writer.isOpened(); }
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
  if (width % 2 != 0 || height % 2 != 0) {  // OpenCV's writer would crop the frames silently
    delete impl_;
    throw RenderError(
        fmt::format("'{}': a video's width and height must be even (every codec here stores colour "
                    "at half resolution), not {} x {}",
                    path, width, height));
  }
  std::string tried;
  if (extension == ".mp4") {
    try {
      const std::string partial = partial_path(requested).string();
      impl_->h264 = std::make_unique<H264File>(partial, fps, width, height);
      path_ = path;
      partial_ = partial;
      codec_ = "avc1";
      return;
    } catch (const RenderError& e) {
      tried = fmt::format("avc1 through libx264 in {} ({})", path, e.what());
    }
  }
  for (const auto& [codec, file] : tries) {
    const int fourcc = cv::VideoWriter::fourcc(codec[0], codec[1], codec[2], codec[3]);
    const std::string partial = partial_path(file).string();
    try {
      impl_->writer.open(partial, cv::CAP_FFMPEG, fourcc, fps, cv::Size(width, height), true);
    } catch (const cv::Exception&) {
    }
    if (impl_->writer.isOpened()) {
      path_ = file.string();
      partial_ = partial;
      codec_ = codec;
      return;
    }
    tried += fmt::format("{}{} through OpenCV in {}", tried.empty() ? "" : ", ", codec, file.string());
  }
  delete impl_;
  impl_ = nullptr;
  throw RenderError(
      fmt::format("'{}': no video writer opens ({} tried; is the folder writable, and OpenCV "
                  "built with FFmpeg?)",
                  path, tried));
}

VideoFile::~VideoFile() {
  abandon();
  delete impl_;
}

void VideoFile::abandon() noexcept {
  if (impl_ && impl_->h264) {
    try {
      impl_->h264.reset();  // releases the encoder and the file without finishing it
    } catch (...) {
    }
  }
  if (impl_ && impl_->writer.isOpened()) {
    try {
      impl_->writer.release();
    } catch (...) {
    }
  }
  if (!partial_.empty()) {
    std::error_code ec;
    fs::remove(partial_, ec);
    partial_.clear();
  }
}

void VideoFile::write(const cv::Mat& bgr) {
  if (!impl_ || !impl_->is_open()) throw RenderError(fmt::format("'{}': the video is closed", path_));
  if (bgr.cols != width_ || bgr.rows != height_ || bgr.type() != CV_8UC3) {
    throw RenderError(fmt::format("'{}': frame {} is {} x {} (type {}), the video is {} x {} BGR", path_,
                                  frames_, bgr.cols, bgr.rows, bgr.type(), width_, height_));
  }
  if (impl_->h264) {
    try {
      impl_->h264->write(bgr);
    } catch (const RenderError& e) {
      throw RenderError(fmt::format("'{}': frame {}: {}", path_, frames_, e.what()));
    }
  } else {
    impl_->writer.write(bgr);
  }
  ++frames_;
}

void VideoFile::close() {
  if (!impl_ || !impl_->is_open()) return;
  try {
    if (impl_->h264) {
      const std::unique_ptr<H264File> h264 = std::move(impl_->h264);  // closed once, even when it fails
      try {
        h264->close();  // every write and the trailer checked
      } catch (const RenderError& e) {
        throw RenderError(fmt::format("'{}': {}", path_, e.what()));
      }
    } else {
      impl_->writer.release();
      // OpenCV's writer reports no write error (a full disk gave a file of 10 of 60 frames): the
      // file is read back for its frame count, from the container's index.
      cv::VideoCapture capture(partial_, cv::CAP_FFMPEG);
      const double held = capture.isOpened() ? capture.get(cv::CAP_PROP_FRAME_COUNT) : 0.0;
      if (std::lround(held) != frames_) {
        throw RenderError(fmt::format("'{}': the video file holds {} of its {} frames (is the disk full?)",
                                      path_, std::lround(held), frames_));
      }
    }
    std::error_code ec;
    if (!fs::exists(partial_, ec) || fs::file_size(partial_, ec) == 0) {
      throw RenderError(fmt::format("'{}': the video file is missing or empty after closing", path_));
    }
    fs::rename(partial_, path_, ec);  // atomic: a reader sees the whole video or none
    if (ec) throw RenderError(fmt::format("'{}': cannot rename the finished video ({})", path_, ec.message()));
    partial_.clear();
  } catch (...) {
    abandon();
    throw;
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
  {
    std::lock_guard lock(mutex_);
    closing_ = true;
    queued_.clear();
    changed_.notify_all();
  }
  if (worker_.joinable()) worker_.join();
}  // file_'s destructor removes an unfinished file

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
