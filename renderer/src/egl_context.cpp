#include "vlic/renderer/egl_context.h"

#include "vlic/renderer/internal/gl.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>

#include <cstdio>
#include <string>
#include <vector>

namespace vlic::renderer {

namespace {

std::string egl_error_string(EGLint e) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "EGL error 0x%04x", e);
  return buf;
}

struct Attempt {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
};

// Initialises `dpy` and creates a 4.5 core context on it, current with no surface.
bool try_display(EGLDisplay dpy, Attempt& out, std::string& why) {
  if (dpy == EGL_NO_DISPLAY) {
    why = "no display";
    return false;
  }
  EGLint major = 0, minor = 0;
  if (!eglInitialize(dpy, &major, &minor)) {
    why = "eglInitialize: " + egl_error_string(eglGetError());
    return false;
  }
  if (!eglBindAPI(EGL_OPENGL_API)) {
    why = "eglBindAPI(OpenGL): " + egl_error_string(eglGetError());
    eglTerminate(dpy);
    return false;
  }
  const EGLint config_attribs[] = {EGL_SURFACE_TYPE,
                                   EGL_PBUFFER_BIT,
                                   EGL_RENDERABLE_TYPE,
                                   EGL_OPENGL_BIT,
                                   EGL_RED_SIZE,
                                   8,
                                   EGL_GREEN_SIZE,
                                   8,
                                   EGL_BLUE_SIZE,
                                   8,
                                   EGL_NONE};
  EGLConfig config = nullptr;
  EGLint n = 0;
  if (!eglChooseConfig(dpy, config_attribs, &config, 1, &n) || n == 0) config = nullptr;
  // Without a config, EGL_KHR_no_config_context lets us go on: we render to FBOs only.
  const EGLint ctx_attribs[] = {
      EGL_CONTEXT_MAJOR_VERSION,           4,       EGL_CONTEXT_MINOR_VERSION, 5, EGL_CONTEXT_OPENGL_PROFILE_MASK,
      EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
  EGLContext ctx = eglCreateContext(dpy, config, EGL_NO_CONTEXT, ctx_attribs);
  if (ctx == EGL_NO_CONTEXT) {
    why = "eglCreateContext(OpenGL 4.5 core): " + egl_error_string(eglGetError());
    eglTerminate(dpy);
    return false;
  }
  if (!eglMakeCurrent(dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, ctx)) {
    why = "eglMakeCurrent(no surface): " + egl_error_string(eglGetError());
    eglDestroyContext(dpy, ctx);
    eglTerminate(dpy);
    return false;
  }
  out = {dpy, ctx};
  return true;
}

const char* gl_string(GLenum e) {
  const auto* s = reinterpret_cast<const char*>(glGetString(e));
  return s ? s : "?";
}

}  // namespace

EglContext::EglContext(const EglOptions& opt) {
  std::string report;
  Attempt got;
  auto query_devices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
  if (query_devices) {
    EGLDeviceEXT devices[16];
    EGLint count = 0;
    if (query_devices(16, devices, &count) && count > 0) {
      for (EGLint i = 0; i < count && !got.context; ++i) {
        if (opt.device >= 0 && i != opt.device) continue;
        std::string why;
        EGLDisplay dpy = eglGetPlatformDisplay(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr);
        if (try_display(dpy, got, why)) {
          info_.platform = "device " + std::to_string(i);
        } else {
          report += "device " + std::to_string(i) + ": " + why + "; ";
        }
      }
      if (opt.device >= count) report += "device " + std::to_string(opt.device) + ": no such device; ";
    } else {
      report += "eglQueryDevicesEXT: no devices; ";
    }
  } else {
    report += "EGL_EXT_device_enumeration unavailable; ";
  }
  // A device asked for by index is not silently replaced by software rendering.
  if (!got.context && opt.allow_surfaceless && opt.device < 0) {
    std::string why;
    EGLDisplay dpy = eglGetPlatformDisplay(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    if (try_display(dpy, got, why)) {
      info_.platform = "surfaceless";
    } else {
      report += "surfaceless: " + why + "; ";
    }
  }
  if (!got.context) throw RendererError("no OpenGL 4.5 core context through EGL: " + report);
  display_ = got.display;
  context_ = got.context;
  info_.vendor = gl_string(GL_VENDOR);
  info_.renderer = gl_string(GL_RENDERER);
  info_.version = gl_string(GL_VERSION);
}

EglContext::~EglContext() {
  eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  eglDestroyContext(display_, context_);
  eglTerminate(display_);
}

void EglContext::make_current() const {
  if (!eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_)) {
    throw RendererError("eglMakeCurrent: " + egl_error_string(eglGetError()));
  }
}

int egl_device_count() {
  auto query_devices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
  if (!query_devices) return 0;
  EGLint count = 0;
  if (!query_devices(0, nullptr, &count)) return 0;
  return static_cast<int>(count);
}

}  // namespace vlic::renderer
