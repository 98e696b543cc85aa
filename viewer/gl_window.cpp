#include "viewer/gl_window.h"

#define GLFW_INCLUDE_GLEXT
#include <GLFW/glfw3.h>
#include <imgui.h>
#include <imgui_impl_glfw.h>
#include <imgui_impl_opengl3.h>

#include <cstring>
#include <mutex>
#include <stdexcept>

namespace geogs::viewer {

namespace {

// GL 3.0 framebuffer entry points, fetched at run time: libGL's ABI only promises GL 1.2 symbols.
PFNGLGENFRAMEBUFFERSPROC pGenFramebuffers = nullptr;
PFNGLDELETEFRAMEBUFFERSPROC pDeleteFramebuffers = nullptr;
PFNGLBINDFRAMEBUFFERPROC pBindFramebuffer = nullptr;
PFNGLFRAMEBUFFERTEXTURE2DPROC pFramebufferTexture2D = nullptr;
PFNGLBLITFRAMEBUFFERPROC pBlitFramebuffer = nullptr;
PFNGLCHECKFRAMEBUFFERSTATUSPROC pCheckFramebufferStatus = nullptr;

std::string glfwLastError() {
  const char* d = nullptr;
  const int code = glfwGetError(&d);
  return code == GLFW_NO_ERROR ? std::string("unknown GLFW error") : std::string(d ? d : "GLFW error");
}

std::mutex g_glfw_mutex;
int g_glfw_users = 0;

}  // namespace

Texture::~Texture() {
  if (id_) glDeleteTextures(1, &id_);
}

void Texture::upload(const ImageRGB8& image) {
  if (image.empty() || image.channels() != 3) return;
  if (!id_) {
    glGenTextures(1, &id_);
    glBindTexture(GL_TEXTURE_2D, id_);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  }
  glBindTexture(GL_TEXTURE_2D, id_);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);  // rows of 3 w bytes, not padded to 4
  if (image.width() != width_ || image.height() != height_) {
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, image.width(), image.height(), 0, GL_RGB, GL_UNSIGNED_BYTE, image.data());
    width_ = image.width();
    height_ = image.height();
  } else {
    glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, width_, height_, GL_RGB, GL_UNSIGNED_BYTE, image.data());
  }
}

GlWindow::GlWindow(int width, int height, const std::string& title, bool resizable) {
  {
    std::lock_guard<std::mutex> lock(g_glfw_mutex);
    if (g_glfw_users == 0 && !glfwInit()) throw std::runtime_error("cannot initialise GLFW: " + glfwLastError());
    ++g_glfw_users;
  }
  glfwWindowHint(GLFW_RESIZABLE, resizable ? GLFW_TRUE : GLFW_FALSE);
  glfwWindowHint(GLFW_SCALE_TO_MONITOR, GLFW_FALSE);  // sizes are framebuffer pixels (the screenshot is exact)
  window_ = glfwCreateWindow(width, height, title.c_str(), nullptr, nullptr);
  if (!window_) {
    const std::string why = glfwLastError();
    std::lock_guard<std::mutex> lock(g_glfw_mutex);
    if (--g_glfw_users == 0) glfwTerminate();
    throw std::runtime_error("cannot open a GL window: " + why);
  }
  glfwMakeContextCurrent(window_);
  glfwSwapInterval(0);  // the loop paces itself; vsync would cap the map-render feedback at the display rate
  pGenFramebuffers = reinterpret_cast<PFNGLGENFRAMEBUFFERSPROC>(glfwGetProcAddress("glGenFramebuffers"));
  pDeleteFramebuffers = reinterpret_cast<PFNGLDELETEFRAMEBUFFERSPROC>(glfwGetProcAddress("glDeleteFramebuffers"));
  pBindFramebuffer = reinterpret_cast<PFNGLBINDFRAMEBUFFERPROC>(glfwGetProcAddress("glBindFramebuffer"));
  pFramebufferTexture2D = reinterpret_cast<PFNGLFRAMEBUFFERTEXTURE2DPROC>(glfwGetProcAddress("glFramebufferTexture2D"));
  pBlitFramebuffer = reinterpret_cast<PFNGLBLITFRAMEBUFFERPROC>(glfwGetProcAddress("glBlitFramebuffer"));
  pCheckFramebufferStatus =
      reinterpret_cast<PFNGLCHECKFRAMEBUFFERSTATUSPROC>(glfwGetProcAddress("glCheckFramebufferStatus"));
  if (!pGenFramebuffers || !pBindFramebuffer || !pFramebufferTexture2D || !pBlitFramebuffer) {
    glfwDestroyWindow(window_);
    throw std::runtime_error("the GL context lacks framebuffer objects (OpenGL 3.0): " + renderer());
  }
  pGenFramebuffers(1, &read_fbo_);
  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini written into the working directory
  ImGui::StyleColorsDark();
  ImGui_ImplGlfw_InitForOpenGL(window_, true);
  ImGui_ImplOpenGL3_Init("#version 130");
}

GlWindow::~GlWindow() {
  glfwMakeContextCurrent(window_);
  ImGui_ImplOpenGL3_Shutdown();
  ImGui_ImplGlfw_Shutdown();
  ImGui::DestroyContext();
  if (read_fbo_ && pDeleteFramebuffers) pDeleteFramebuffers(1, &read_fbo_);
  glfwDestroyWindow(window_);
  std::lock_guard<std::mutex> lock(g_glfw_mutex);
  if (--g_glfw_users == 0) glfwTerminate();
}

bool GlWindow::shouldClose() const { return glfwWindowShouldClose(window_); }
void GlWindow::requestClose() { glfwSetWindowShouldClose(window_, GLFW_TRUE); }

void GlWindow::framebufferSize(int* width, int* height) const { glfwGetFramebufferSize(window_, width, height); }

void GlWindow::beginFrame(float gray) {
  glfwPollEvents();
  ImGui_ImplOpenGL3_NewFrame();
  ImGui_ImplGlfw_NewFrame();
  ImGui::NewFrame();
  int w = 0, h = 0;
  framebufferSize(&w, &h);
  glViewport(0, 0, w, h);
  glClearColor(gray, gray, gray, 1.0f);
  glClear(GL_COLOR_BUFFER_BIT);
}

void GlWindow::renderImGui() {
  ImGui::Render();
  ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
}

void GlWindow::swap() { glfwSwapBuffers(window_); }

void GlWindow::blit(const Texture& texture, int x, int y, int w, int h) {
  if (texture.empty() || w <= 0 || h <= 0) return;
  int fb_w = 0, fb_h = 0;
  framebufferSize(&fb_w, &fb_h);
  pBindFramebuffer(GL_READ_FRAMEBUFFER, read_fbo_);
  pFramebufferTexture2D(GL_READ_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, texture.id(), 0);
  pBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
  const bool exact = w % texture.width() == 0 && h % texture.height() == 0 && w / texture.width() == h / texture.height();
  // Texture row 0 is the image's top row; GL's window origin is bottom-left, so the destination rectangle is
  // given top edge first (a mirrored blit), which puts row 0 at the top of the window.
  pBlitFramebuffer(0, 0, texture.width(), texture.height(), x, fb_h - y, x + w, fb_h - y - h, GL_COLOR_BUFFER_BIT,
                   exact ? GL_NEAREST : GL_LINEAR);
  pBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
}

ImageRGB8 GlWindow::readPixels(int x, int y, int w, int h) const {
  int fb_w = 0, fb_h = 0;
  framebufferSize(&fb_w, &fb_h);
  ImageRGB8 bottom_up(w, h, 3);
  glReadBuffer(GL_BACK);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(x, fb_h - y - h, w, h, GL_RGB, GL_UNSIGNED_BYTE, bottom_up.data());
  ImageRGB8 out(w, h, 3);
  const size_t row = static_cast<size_t>(w) * 3;
  for (int r = 0; r < h; ++r) std::memcpy(out.data() + r * row, bottom_up.data() + (h - 1 - r) * row, row);
  return out;
}

std::string GlWindow::renderer() const {
  const auto* r = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
  const auto* v = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  return std::string(r ? r : "?") + " / OpenGL " + (v ? v : "?");
}

}  // namespace geogs::viewer
