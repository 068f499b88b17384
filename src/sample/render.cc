#include "sample/render.h"

#include <GL/osmesa.h>
#include <dlfcn.h>

#include <cstring>
#include <mutex>
#include <string>
#include <thread>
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
  decltype(&OSMesaGetCurrentContext) get_current_context = nullptr;
  std::string error;
};

// Every call into OSMesa and MuJoCo's GL renderer (context creation, mjr_render/mjr_readPixels,
// mjr_freeContext, context destruction) holds this lock, process-wide. Each Renderer still has
// its own context, current only on the thread that created it; the lock makes sure that at most
// one thread runs Mesa code at a time. Two contexts of one process share Mesa's llvmpipe screen
// (one pipe_screen for every OSMesa context: its JIT, shader and resource state) and MuJoCo's
// GL function table; `demian eval --jobs 2` crashed inside libOSMesa (SIGSEGV, a read, in an
// episode thread, about once per 1,000-2,000 episodes) with two such contexts rendering at
// once. Which Mesa code faulted is not known; with the lock, Mesa's shared state is never used
// by two contexts at once (docs/eval.md, "Rendering from several threads", with the stress
// benchmark's figures).
// The cost should be small (not measured yet): llvmpipe rasterises with its own threads, so one render uses
// every core already, and the other episode's physics and policy round trip still run meanwhile.
std::mutex& GlLock() {
  static std::mutex mu;
  return mu;
}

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
    api.get_current_context =
        reinterpret_cast<decltype(&OSMesaGetCurrentContext)>(dlsym(lib, "OSMesaGetCurrentContext"));
    if (!api.create_context_ext || !api.make_current || !api.destroy_context || !api.get_current_context) {
      api.create_context_ext = nullptr;
      api.error =
          "libOSMesa lacks OSMesaCreateContextExt/OSMesaMakeCurrent/OSMesaDestroyContext/OSMesaGetCurrentContext";
    }
  });
  return api;
}

}  // namespace

struct Renderer::State {
  const mjModel* model = nullptr;
  int width = 0;
  int height = 0;
  std::thread::id owner;  // the thread that created the context; the only one that may use it
  OSMesaContext context = nullptr;
  std::vector<unsigned char> buffer;  // OSMesa's RGBA colour buffer
  mjvScene scene;
  mjvOption option;
  mjrContext render_context;
  bool scene_ready = false;
  bool mujoco_ready = false;

  // Makes this context current on the calling thread unless it already is (another Renderer
  // of the same thread may have been made current since). Call with GlLock() held.
  bool MakeCurrent() {
    const OsMesa& osmesa = LoadOsMesa();
    if (osmesa.get_current_context() == context) return true;
    return osmesa.make_current(context, buffer.data(), GL_UNSIGNED_BYTE, model->vis.global.offwidth,
                               model->vis.global.offheight) != 0;
  }

  ~State() {
    if (scene_ready) mjv_freeScene(&scene);  // CPU memory only
    if (context == nullptr) return;
    std::lock_guard lock(GlLock());
    // mjr_freeContext deletes GL objects of whatever context is current, so it runs only with
    // this one current on its own thread; elsewhere the objects go with the context below.
    if (mujoco_ready && std::this_thread::get_id() == owner && MakeCurrent()) mjr_freeContext(&render_context);
    LoadOsMesa().destroy_context(context);
    // The colour buffer (a member) is freed after this: Mesa no longer refers to it.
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
  s->owner = std::this_thread::get_id();
  const OsMesa& osmesa = LoadOsMesa();
  if (!osmesa.create_context_ext) return Status::Unavailable("OSMesa: " + osmesa.error);
  mjv_defaultOption(&s->option);
  mjv_defaultScene(&s->scene);
  mjv_makeScene(model, &s->scene, 2000);
  s->scene_ready = true;
  {
    // On an early return the lock is released before `s` is destroyed (~State takes it again).
    std::lock_guard lock(GlLock());
    s->context = osmesa.create_context_ext(OSMESA_RGBA, 24, 8, 0, nullptr);
    if (s->context == nullptr)
      return Status::Unavailable("OSMesa: cannot create an RGBA context with a 24-bit depth buffer");
    // OSMesa renders into the default framebuffer of this buffer; MuJoCo then draws into its own
    // offscreen framebuffer object, which needs the context current first.
    s->buffer.resize(static_cast<size_t>(model->vis.global.offwidth) * model->vis.global.offheight * 4);
    if (!s->MakeCurrent()) return Status::Unavailable("OSMesa: cannot make the context current");
    mjr_defaultContext(&s->render_context);
    mjr_makeContext(model, &s->render_context, mjFONTSCALE_100);
    s->mujoco_ready = true;
    mjr_setBuffer(mjFB_OFFSCREEN, &s->render_context);
    if (s->render_context.currentBuffer != mjFB_OFFSCREEN)
      return Status::Unavailable("MuJoCo: the OSMesa context has no offscreen framebuffer");
  }
  return Renderer(std::move(s));
}

Result<Image> Renderer::Render(mjData* data, const std::string& camera) {
  State& s = *state_;
  if (std::this_thread::get_id() != s.owner)
    return Status::Internal("Renderer::Render on a thread other than the one that created the renderer");
  int id = mj_name2id(s.model, mjOBJ_CAMERA, camera.c_str());
  if (id < 0) return Status::InvalidArgument("the sample model has no camera '" + camera + "'");
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  cam.type = mjCAMERA_FIXED;
  cam.fixedcamid = id;
  mjv_updateScene(s.model, data, &s.option, nullptr, &cam, mjCAT_ALL, &s.scene);  // no GL
  mjrRect viewport = {0, 0, s.width, s.height};

  Image out;
  out.width = s.width;
  out.height = s.height;
  out.rgb.resize(static_cast<size_t>(s.width) * s.height * 3);
  std::vector<unsigned char> bottom_up(out.rgb.size());
  {
    std::lock_guard lock(GlLock());
    if (!s.MakeCurrent()) return Status::Unavailable("OSMesa: cannot make the context current");
    mjr_render(viewport, &s.scene, &s.render_context);
    // glReadPixels waits for llvmpipe to finish the frame, so no rasteriser thread is still
    // working for this context when the lock is released.
    mjr_readPixels(bottom_up.data(), nullptr, viewport, &s.render_context);
  }
  const size_t row = static_cast<size_t>(s.width) * 3;
  for (int y = 0; y < s.height; ++y) {
    std::memcpy(out.rgb.data() + static_cast<size_t>(y) * row,
                bottom_up.data() + static_cast<size_t>(s.height - 1 - y) * row, row);
  }
  return out;
}

}  // namespace demian::sample
