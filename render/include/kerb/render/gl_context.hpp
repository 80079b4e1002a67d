// A headless OpenGL context: OSMesa (Mesa's off-screen renderer on llvmpipe: no display, no GPU),
// with a multisampled framebuffer for anti-aliasing that is resolved into the OSMesa buffer.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace kerb::render {

/// A rendering or video failure: the message names the file or the GL call and the reason.
class RenderError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// How a frame's edges are smoothed.
struct AntiAliasing {
  int samples = 1;  ///< multisampling: frames drawn into a multisampled framebuffer, then blitted
  /// supersampling: frames drawn at this many times the size (1 to 4), then averaged down
  double supersample = 2.0;
};

/// An OSMesa context with its own RGBA buffer, current on the thread that created it (one context
/// per thread). With multisampling, frames are drawn into a multisampled framebuffer object that
/// finish_frame() blits into the OSMesa buffer; with supersampling, into a larger OSMesa buffer that
/// finish_frame() averages down (area filter). finish_frame() waits for the renderer (llvmpipe fills
/// the buffer only on glFinish). Rows are stored top-down (OSMESA_Y_UP = 0).
class GlContext {
 public:
  /// Creates a compatibility-profile context for frames of width x height pixels. Throws RenderError
  /// when OSMesa or the framebuffer cannot be created.
  GlContext(int width, int height, AntiAliasing anti_aliasing = {});
  ~GlContext();
  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;

  /// Throws the RenderError the constructor throws for these settings (a frame size outside 16..8192
  /// pixels once supersampled, supersampling outside 1..4, or multisampling with supersampling),
  /// without making a context.
  static void check(int width, int height, AntiAliasing anti_aliasing = {});

  /// Binds the frame's (multisampled) framebuffer and sets the viewport; draw after this.
  void begin_frame();
  /// Resolves the frame into the OSMesa buffer, waits for it and returns its pixels: RGBA, 8 bits per
  /// channel, width x height, top row first. Valid until the next begin_frame().
  const std::uint8_t* finish_frame();

  /// True when this context is current on the calling thread.
  bool is_current() const;
  /// A number unique to this context in the process, never reused (addresses are).
  std::uint64_t id() const { return id_; }
  /// The id of the context current on the calling thread; 0 when none is.
  static std::uint64_t current_id();
  /// Width, pixels.
  int width() const { return width_; }
  /// Height, pixels.
  int height() const { return height_; }
  /// Multisampling of the frame (1: none).
  int samples() const { return samples_; }
  /// Supersampling factor (1: none).
  double supersample() const { return supersample_; }
  /// GL_VERSION and GL_RENDERER, e.g.
  /// "4.5 (Compatibility Profile) Mesa 22.3.6 / llvmpipe (LLVM 15.0.6, 256 bits)".
  const std::string& description() const { return description_; }

 private:
  void make_current();
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::vector<std::uint8_t> pixels_;   // the OSMesa colour buffer (supersampled size)
  std::vector<std::uint8_t> reduced_;  // the frame averaged down, with supersampling
  int width_ = 0, height_ = 0, samples_ = 1;
  double supersample_ = 1.0;
  int render_width_ = 0, render_height_ = 0;  // the drawn size (supersampled)
  std::string description_;
  std::uint64_t id_ = 0;
};

}  // namespace kerb::render
