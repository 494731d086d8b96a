#include "mujoco_support.h"

#include <GL/osmesa.h>

#include <cstring>
#include <mutex>

#include "ipress/base/error.h"

namespace ipress::sim::detail {
namespace {

void throw_mujoco_error(const char* msg) { throw Error(std::string("MuJoCo error: ") + msg); }
void throw_mujoco_warning(const char* msg) { throw Error(std::string("MuJoCo warning: ") + msg); }

// The XML compiler and GL function loading are not documented as thread-safe in MuJoCo 2.2.2.
std::mutex& mujoco_mutex() {
  static std::mutex m;
  return m;
}

}  // namespace

void install_mujoco_handlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    mju_user_error = throw_mujoco_error;
    mju_user_warning = throw_mujoco_warning;
  });
}

mjModel* load_model_from_xml(const std::string& xml) {
  install_mujoco_handlers();
  std::lock_guard<std::mutex> lock(mujoco_mutex());
  mjVFS vfs;
  mj_defaultVFS(&vfs);
  const char* name = "ipress_cell.xml";
  if (mj_makeEmptyFileVFS(&vfs, name, static_cast<int>(xml.size())) != 0)
    throw Error("MuJoCo VFS: cannot allocate the model file");
  const int i = mj_findFileVFS(&vfs, name);
  std::memcpy(vfs.filedata[i], xml.data(), xml.size());
  char err[1000] = {0};
  mjModel* m = mj_loadXML(name, &vfs, err, sizeof(err));
  mj_deleteVFS(&vfs);
  if (!m) throw Error(std::string("MuJoCo cannot compile the cell model: ") + err);
  return m;
}

OffscreenRenderer::OffscreenRenderer(int height, int width) : height_(height), width_(width) {
  install_mujoco_handlers();
  OSMesaContext ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
  if (!ctx) throw Error("OSMesa: cannot create an offscreen GL context");
  osmesa_ = ctx;
  frame_.assign(static_cast<size_t>(height) * width * 4, 0);
  make_current();
  mjv_defaultScene(&scene_);
  mjr_defaultContext(&context_);
  mjv_defaultOption(&option_);
  mjv_defaultCamera(&camera_);
}

OffscreenRenderer::~OffscreenRenderer() {
  if (osmesa_) {
    make_current();
    if (have_context_) {
      mjr_freeContext(&context_);
      mjv_freeScene(&scene_);
    }
    OSMesaDestroyContext(static_cast<OSMesaContext>(osmesa_));
  }
}

void OffscreenRenderer::make_current() {
  if (!OSMesaMakeCurrent(static_cast<OSMesaContext>(osmesa_), frame_.data(), GL_UNSIGNED_BYTE, width_,
                         height_))
    throw Error("OSMesa: cannot make the offscreen GL context current");
}

void OffscreenRenderer::set_model(const mjModel* m) {
  make_current();
  if (m->vis.global.offwidth != width_ || m->vis.global.offheight != height_)
    throw Error("renderer: the model's offscreen buffer does not match the renderer's image size");
  std::lock_guard<std::mutex> lock(mujoco_mutex());
  if (have_context_) {
    mjr_freeContext(&context_);
    mjv_freeScene(&scene_);
  }
  mjv_makeScene(m, &scene_, 200);
  mjr_makeContext(m, &context_, mjFONTSCALE_100);
  have_context_ = true;
  mjr_setBuffer(mjFB_OFFSCREEN, &context_);
  if (context_.currentBuffer != mjFB_OFFSCREEN)
    throw Error("renderer: the offscreen framebuffer is not supported by this GL context");
}

void OffscreenRenderer::render(const mjModel* m, mjData* d, int camid, std::vector<uint8_t>& rgb) {
  if (!have_context_) throw Error("renderer: render() before set_model()");
  make_current();
  mjr_setBuffer(mjFB_OFFSCREEN, &context_);
  camera_.type = mjCAMERA_FIXED;
  camera_.fixedcamid = camid;
  mjv_updateScene(m, d, &option_, nullptr, &camera_, mjCAT_ALL, &scene_);
  const mjrRect viewport = {0, 0, width_, height_};
  mjr_render(viewport, &scene_, &context_);
  flipped_.resize(static_cast<size_t>(height_) * width_ * 3);
  mjr_readPixels(flipped_.data(), nullptr, viewport, &context_);
  // mjr_readPixels returns rows bottom-up
  rgb.resize(flipped_.size());
  const size_t row = static_cast<size_t>(width_) * 3;
  for (int r = 0; r < height_; ++r)
    std::memcpy(rgb.data() + r * row, flipped_.data() + (height_ - 1 - r) * row, row);
}

}  // namespace ipress::sim::detail
