#include "kerb/render/gl_context.hpp"

#define GL_GLEXT_PROTOTYPES 1
#include <GL/gl.h>
#include <GL/glext.h>
#include <GL/osmesa.h>
#include <fmt/format.h>

#include <atomic>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace kerb::render {

namespace {

// The mean of every K x K block of a `width`*K x `height`*K RGBA image, rounded to nearest (what
// OpenCV's INTER_AREA gives for a whole factor), into a width x height one. Written out rather than
// cv::resize: that one spreads over OpenCV's thread pool, whose spinning workers then compete with
// llvmpipe's and x264's, and it allocates a buffer per call.
template <int K>
void box_average(const std::uint8_t* source, int width, int height, std::uint8_t* out) {
  const std::size_t source_row = static_cast<std::size_t>(width) * K * 4;
  for (int y = 0; y < height; ++y) {
    const std::uint8_t* rows = source + static_cast<std::size_t>(y) * K * source_row;
    std::uint8_t* o = out + static_cast<std::size_t>(y) * width * 4;
    for (int x = 0; x < width; ++x) {
      for (int c = 0; c < 4; ++c) {
        unsigned sum = 0;
        for (int dy = 0; dy < K; ++dy) {
          const std::uint8_t* r =
              rows + static_cast<std::size_t>(dy) * source_row + static_cast<std::size_t>(x) * K * 4;
          for (int dx = 0; dx < K; ++dx) sum += r[4 * dx + c];
        }
        o[4 * x + c] = static_cast<std::uint8_t>((sum + K * K / 2) / (K * K));
      }
    }
  }
}

std::atomic<std::uint64_t> next_context_id{1};
thread_local std::uint64_t current_context_id = 0;  // of the context made current on this thread

}  // namespace

struct GlContext::Impl {
  OSMesaContext context = nullptr;
  GLuint framebuffer = 0, colour = 0, depth = 0;  // the multisampled frame
  GLuint resolved = 0, resolved_colour = 0;       // its single-sample resolve target
};

GlContext::GlContext(int width, int height, AntiAliasing aa)
    : impl_(std::make_unique<Impl>()),
      width_(width),
      height_(height),
      samples_(aa.samples < 1 ? 1 : aa.samples),
      supersample_(aa.supersample),
      id_(next_context_id.fetch_add(1)) {
  check(width, height, aa);
  render_width_ = static_cast<int>(std::lround(width * supersample_));
  render_height_ = static_cast<int>(std::lround(height * supersample_));
  const int w = render_width_, h = render_height_;
  // Mesa 22.3's OSMesa gives OpenGL 4.5 in the compatibility profile (fixed-function drawing plus
  // framebuffer objects); 3.0 is all we need.
  const int attributes[] = {OSMESA_FORMAT,
                            OSMESA_RGBA,
                            OSMESA_DEPTH_BITS,
                            24,
                            OSMESA_STENCIL_BITS,
                            0,
                            OSMESA_ACCUM_BITS,
                            0,
                            OSMESA_PROFILE,
                            OSMESA_COMPAT_PROFILE,
                            OSMESA_CONTEXT_MAJOR_VERSION,
                            3,
                            OSMESA_CONTEXT_MINOR_VERSION,
                            0,
                            0};
  impl_->context = OSMesaCreateContextAttribs(attributes, nullptr);
  if (!impl_->context)
    throw RenderError("render: OSMesaCreateContextAttribs failed (no OSMesa OpenGL 3.0 context)");
  pixels_.assign(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 4, 0);
  if (supersample_ > 1.0)
    reduced_.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 4, 0);
  make_current();
  OSMesaPixelStore(OSMESA_Y_UP, 0);  // top row first, as images are stored
  description_ = fmt::format("{} / {}", reinterpret_cast<const char*>(glGetString(GL_VERSION)),
                             reinterpret_cast<const char*>(glGetString(GL_RENDERER)));
  if (samples_ > 1) {
    GLint max_samples = 0;
    glGetIntegerv(GL_MAX_SAMPLES, &max_samples);
    if (max_samples < samples_) samples_ = max_samples < 1 ? 1 : max_samples;
  }
  if (samples_ > 1) {
    glGenFramebuffers(1, &impl_->framebuffer);
    glBindFramebuffer(GL_FRAMEBUFFER, impl_->framebuffer);
    glGenRenderbuffers(1, &impl_->colour);
    glBindRenderbuffer(GL_RENDERBUFFER, impl_->colour);
    glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples_, GL_RGBA8, width, height);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, impl_->colour);
    glGenRenderbuffers(1, &impl_->depth);
    glBindRenderbuffer(GL_RENDERBUFFER, impl_->depth);
    glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples_, GL_DEPTH_COMPONENT24, width, height);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, impl_->depth);
    const GLenum status = glCheckFramebufferStatus(GL_FRAMEBUFFER);
    if (status != GL_FRAMEBUFFER_COMPLETE) {
      throw RenderError(fmt::format("render: the {}x multisampled framebuffer is incomplete (status 0x{:x})",
                                    samples_, status));
    }
    glGenFramebuffers(1, &impl_->resolved);
    glBindFramebuffer(GL_FRAMEBUFFER, impl_->resolved);
    glGenRenderbuffers(1, &impl_->resolved_colour);
    glBindRenderbuffer(GL_RENDERBUFFER, impl_->resolved_colour);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, impl_->resolved_colour);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      throw RenderError("render: the resolve framebuffer is incomplete");
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
  }
}

void GlContext::check(int width, int height, AntiAliasing aa) {
  const double supersample = aa.supersample;
  if (!(supersample >= 1.0 && supersample <= 4.0))
    throw RenderError(fmt::format("render: supersampling {} must be 1 to 4", supersample));
  const long render_width = std::lround(width * supersample), render_height = std::lround(height * supersample);
  if (width < 16 || height < 16 || render_width > 8192 || render_height > 8192) {
    throw RenderError(fmt::format("render: frame size {} x {} (x{} supersampled) must be within 16..8192 pixels",
                                  width, height, supersample));
  }
  if (aa.samples > 1 && supersample > 1.0) throw RenderError("render: choose multisampling or supersampling, not both");
}

GlContext::~GlContext() {
  if (!impl_ || !impl_->context) return;
  make_current();
  if (impl_->framebuffer) glDeleteFramebuffers(1, &impl_->framebuffer);
  if (impl_->colour) glDeleteRenderbuffers(1, &impl_->colour);
  if (impl_->depth) glDeleteRenderbuffers(1, &impl_->depth);
  if (impl_->resolved) glDeleteFramebuffers(1, &impl_->resolved);
  if (impl_->resolved_colour) glDeleteRenderbuffers(1, &impl_->resolved_colour);
  OSMesaDestroyContext(impl_->context);
  current_context_id = 0;  // it was made current above
}

void GlContext::make_current() {
  if (!OSMesaMakeCurrent(impl_->context, pixels_.data(), GL_UNSIGNED_BYTE, render_width_, render_height_)) {
    throw RenderError("render: OSMesaMakeCurrent failed");
  }
  current_context_id = id_;
}

std::uint64_t GlContext::current_id() {
  return current_context_id;
}

bool GlContext::is_current() const {
  return OSMesaGetCurrentContext() == impl_->context;
}

void GlContext::begin_frame() {
  if (OSMesaGetCurrentContext() != impl_->context) make_current();
  glBindFramebuffer(GL_FRAMEBUFFER, impl_->framebuffer);  // 0 without multisampling
  glViewport(0, 0, render_width_, render_height_);
}

const std::uint8_t* GlContext::finish_frame() {
  if (impl_->framebuffer) {
    glBindFramebuffer(GL_READ_FRAMEBUFFER, impl_->framebuffer);
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
    glBlitFramebuffer(0, 0, width_, height_, 0, 0, width_, height_, GL_COLOR_BUFFER_BIT, GL_NEAREST);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
  }
  glFinish();
  const GLenum error = glGetError();
  if (error != GL_NO_ERROR) throw RenderError(fmt::format("render: OpenGL error 0x{:x} in the frame", error));
  if (render_width_ == width_ && render_height_ == height_) return pixels_.data();
  if (render_width_ == 2 * width_ && render_height_ == 2 * height_) {
    box_average<2>(pixels_.data(), width_, height_, reduced_.data());
  } else if (render_width_ == 4 * width_ && render_height_ == 4 * height_) {
    box_average<4>(pixels_.data(), width_, height_, reduced_.data());
  } else {  // a fractional factor
    const cv::Mat large(render_height_, render_width_, CV_8UC4, pixels_.data());
    cv::Mat small(height_, width_, CV_8UC4, reduced_.data());
    cv::resize(large, small, small.size(), 0, 0, cv::INTER_AREA);  // area average over each output pixel
  }
  return reduced_.data();
}

}  // namespace kerb::render
