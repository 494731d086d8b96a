#pragma once
// Private MuJoCo helpers: error handlers that throw, model loading from a string, offscreen renderer.
#include <mujoco/mujoco.h>

#include <cstdint>
#include <string>
#include <vector>

namespace ipress::sim::detail {

/// Installs mju_user_error / mju_user_warning handlers that throw ipress::Error (once per process;
/// MuJoCo's default handler waits for Enter and writes MUJOCO_LOG.TXT).
void install_mujoco_handlers();

/// Compiles an MJCF string (through MuJoCo's virtual file system). Throws ipress::Error with the
/// compiler's message. Caller owns the model (mj_deleteModel).
mjModel* load_model_from_xml(const std::string& xml);

/// An OSMesa context + MuJoCo scene/context rendering one fixed camera offscreen. Not copyable; the
/// GL context is made current on the calling thread at every call, so one renderer per thread (or
/// per cell) works; renderers must not be shared between threads concurrently.
class OffscreenRenderer {
 public:
  OffscreenRenderer(int height, int width);
  ~OffscreenRenderer();
  OffscreenRenderer(const OffscreenRenderer&) = delete;
  OffscreenRenderer& operator=(const OffscreenRenderer&) = delete;

  /// (Re)creates the MuJoCo rendering context for a model (textures, meshes are uploaded).
  void set_model(const mjModel* m);
  /// Renders camera camid of the current state into rgb (H*W*3, row 0 = top).
  void render(const mjModel* m, mjData* d, int camid, std::vector<uint8_t>& rgb);

 private:
  void make_current();
  int height_, width_;
  void* osmesa_ = nullptr;            // OSMesaContext
  std::vector<unsigned char> frame_;  // default framebuffer backing (RGBA)
  std::vector<unsigned char> flipped_;
  mjvScene scene_;
  mjrContext context_;
  mjvOption option_;
  mjvCamera camera_;
  bool have_context_ = false;
};

}  // namespace ipress::sim::detail
