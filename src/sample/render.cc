#include "sample/render.h"

#include <GL/osmesa.h>
#include <dlfcn.h>

#include <cstring>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace demian::sample {
namespace {

// OSMesa is loaded on first use, not linked: it pulls in LLVM (llvmpipe), whose relocations and
// static initialisers cost every demian process ~0.07 s of CPU and ~40 MB of RSS at start-up,
// while only `demian sample` renders. MuJoCo finds the GL entry points through
// OSMesaGetProcAddress once the library is loaded (RTLD_GLOBAL).
struct OsMesa {
  decltype(&OSMesaCreateContextExt) create_context_ext = nullptr;
  decltype(&OSMesaMakeCurrent) make_current = nullptr;
  decltype(&OSMesaDestroyContext) destroy_context = nullptr;
  std::string error;
};

const OsMesa& LoadOsMesa() {
  static OsMesa api;
  static std::once_flag once;
  std::call_once(once, [] {
    void* lib = nullptr;
    for (const char* name : {"libOSMesa.so.8", "libOSMesa.so"}) {
      lib = dlopen(name, RTLD_NOW | RTLD_GLOBAL);
      if (lib) break;
    }
    if (!lib) {
      const char* e = dlerror();
      api.error = "cannot load libOSMesa.so.8: " + std::string(e ? e : "unknown error");
      return;
    }
    api.create_context_ext = reinterpret_cast<decltype(&OSMesaCreateContextExt)>(dlsym(lib, "OSMesaCreateContextExt"));
    api.make_current = reinterpret_cast<decltype(&OSMesaMakeCurrent)>(dlsym(lib, "OSMesaMakeCurrent"));
    api.destroy_context = reinterpret_cast<decltype(&OSMesaDestroyContext)>(dlsym(lib, "OSMesaDestroyContext"));
    if (!api.create_context_ext || !api.make_current || !api.destroy_context) {
      api.create_context_ext = nullptr;
      api.error = "libOSMesa lacks OSMesaCreateContextExt/OSMesaMakeCurrent/OSMesaDestroyContext";
    }
  });
  return api;
}

}  // namespace

struct Renderer::State {
  const mjModel* model = nullptr;
  int width = 0;
  int height = 0;
  OSMesaContext context = nullptr;
  std::vector<unsigned char> buffer;  // OSMesa's RGBA colour buffer
  mjvScene scene;
  mjvOption option;
  mjrContext render_context;
  bool mujoco_ready = false;

  ~State() {
    if (mujoco_ready) {
      mjr_freeContext(&render_context);
      mjv_freeScene(&scene);
    }
    if (context != nullptr) LoadOsMesa().destroy_context(context);
  }
};

Renderer::Renderer(std::unique_ptr<State> state) : state_(std::move(state)) {}
Renderer::~Renderer() = default;
Renderer::Renderer(Renderer&& other) noexcept = default;
Renderer& Renderer::operator=(Renderer&& other) noexcept = default;

Result<Renderer> Renderer::Create(const mjModel* model, int width, int height) {
  if (model == nullptr) return Status::Internal("Renderer::Create without a model");
  if (width < 1 || height < 1 || width > model->vis.global.offwidth || height > model->vis.global.offheight) {
    return Status::InvalidArgument("render size " + std::to_string(width) + "x" + std::to_string(height) +
                                   " exceeds the model's offscreen buffer " +
                                   std::to_string(model->vis.global.offwidth) + "x" +
                                   std::to_string(model->vis.global.offheight));
  }
  auto s = std::make_unique<State>();
  s->model = model;
  s->width = width;
  s->height = height;
  const OsMesa& osmesa = LoadOsMesa();
  if (!osmesa.create_context_ext) return Status::Unavailable("OSMesa: " + osmesa.error);
  s->context = osmesa.create_context_ext(OSMESA_RGBA, 24, 8, 0, nullptr);
  if (s->context == nullptr) return Status::Unavailable("OSMesa: cannot create an RGBA context with a 24-bit depth buffer");
  // OSMesa renders into the default framebuffer of this buffer; MuJoCo then draws into its own
  // offscreen framebuffer object, which needs the context current first.
  s->buffer.resize(static_cast<size_t>(model->vis.global.offwidth) * model->vis.global.offheight * 4);
  if (!osmesa.make_current(s->context, s->buffer.data(), GL_UNSIGNED_BYTE, model->vis.global.offwidth,
                         model->vis.global.offheight)) {
    return Status::Unavailable("OSMesa: cannot make the context current");
  }
  mjv_defaultOption(&s->option);
  mjv_defaultScene(&s->scene);
  mjr_defaultContext(&s->render_context);
  mjv_makeScene(model, &s->scene, 2000);
  mjr_makeContext(model, &s->render_context, mjFONTSCALE_100);
  s->mujoco_ready = true;
  mjr_setBuffer(mjFB_OFFSCREEN, &s->render_context);
  if (s->render_context.currentBuffer != mjFB_OFFSCREEN) {
    return Status::Unavailable("MuJoCo: the OSMesa context has no offscreen framebuffer");
  }
  return Renderer(std::move(s));
}

Result<Image> Renderer::Render(mjData* data, const std::string& camera) {
  State& s = *state_;
  int id = mj_name2id(s.model, mjOBJ_CAMERA, camera.c_str());
  if (id < 0) return Status::InvalidArgument("the sample model has no camera '" + camera + "'");
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  cam.type = mjCAMERA_FIXED;
  cam.fixedcamid = id;
  mjv_updateScene(s.model, data, &s.option, nullptr, &cam, mjCAT_ALL, &s.scene);
  mjrRect viewport = {0, 0, s.width, s.height};
  mjr_render(viewport, &s.scene, &s.render_context);

  Image out;
  out.width = s.width;
  out.height = s.height;
  out.rgb.resize(static_cast<size_t>(s.width) * s.height * 3);
  std::vector<unsigned char> bottom_up(out.rgb.size());
  mjr_readPixels(bottom_up.data(), nullptr, viewport, &s.render_context);
  const size_t row = static_cast<size_t>(s.width) * 3;
  for (int y = 0; y < s.height; ++y) {
    std::memcpy(out.rgb.data() + static_cast<size_t>(y) * row,
                bottom_up.data() + static_cast<size_t>(s.height - 1 - y) * row, row);
  }
  return out;
}

}  // namespace demian::sample
