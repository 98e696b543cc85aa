// A GLFW window with an OpenGL context and Dear ImGui, plus the few GL operations the viewer needs: RGB textures,
// a pixel-exact blit of a texture into the window and read-back of the window's pixels.
#pragma once

#include <string>

#include "core/image.h"

struct GLFWwindow;

namespace geogs::viewer {

/// An RGB8 texture (nearest filtering: the map pane is shown 1:1 whenever it can be).
class Texture {
 public:
  Texture() = default;
  ~Texture();
  Texture(const Texture&) = delete;
  Texture& operator=(const Texture&) = delete;
  /// (Re)allocates when the size changes. Must be called with the window's context current.
  void upload(const ImageRGB8& image);
  unsigned id() const { return id_; }
  int width() const { return width_; }
  int height() const { return height_; }
  bool empty() const { return id_ == 0 || width_ == 0; }

 private:
  unsigned id_ = 0;
  int width_ = 0, height_ = 0;
};

class GlWindow {
 public:
  /// Opens a window of width x height screen pixels. Throws std::runtime_error naming the reason (no display,
  /// no GL context) so that callers can say why and run headless.
  GlWindow(int width, int height, const std::string& title, bool resizable = true);
  ~GlWindow();
  GlWindow(const GlWindow&) = delete;
  GlWindow& operator=(const GlWindow&) = delete;

  GLFWwindow* handle() const { return window_; }
  bool shouldClose() const;
  void requestClose();
  /// Framebuffer size in pixels (what glReadPixels and the blit address).
  void framebufferSize(int* width, int* height) const;
  /// Polls events and starts an ImGui frame; clears the framebuffer to `gray` in [0, 1].
  void beginFrame(float gray = 0.1f);
  /// Draws ImGui's draw data into the back buffer (read it back now for a screenshot with the panel).
  void renderImGui();
  /// Shows the back buffer.
  void swap();
  /// Copies `texture` 1:1 (or scaled, nearest when enlarging by an integer factor, else linear) into the
  /// rectangle of the back buffer whose top-left corner is (x, y), top-left origin, width w, height h.
  void blit(const Texture& texture, int x, int y, int w, int h);
  /// Reads the back buffer's rectangle (top-left origin) as RGB8, rows top to bottom.
  ImageRGB8 readPixels(int x, int y, int w, int h) const;
  /// GL_RENDERER / GL_VERSION strings (tests log them).
  std::string renderer() const;

 private:
  GLFWwindow* window_ = nullptr;
  unsigned read_fbo_ = 0;
};

}  // namespace geogs::viewer
