// Renderers on several threads and several Renderers on one thread (render.h's thread-safety).
#include "sample/render.h"

#include <gtest/gtest.h>

#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "sample/scene.h"
#include "sample/sim.h"

namespace demian::sample {
namespace {

constexpr int kSize = 32;

Simulator MakeSim(int episode) {
  auto sim = Simulator::Create(kSize, kSize);
  EXPECT_TRUE(sim.ok()) << sim.status().ToString();
  sim->Reset(MakeLayout(7, episode, LayoutNeeds{}));
  return std::move(sim).value();
}

// Front and wrist images of `episode`'s layout, rendered alone on the calling thread.
std::vector<Image> Reference(int episode) {
  Simulator sim = MakeSim(episode);
  auto r = Renderer::Create(sim.model(), kSize, kSize);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  std::vector<Image> out;
  for (const char* camera : {"front", "wrist"}) {
    auto im = r->Render(sim.data(), camera);
    EXPECT_TRUE(im.ok()) << im.status().ToString();
    out.push_back(std::move(im).value());
  }
  return out;
}

TEST(Renderer, TwoThreadsRenderWhatEachWouldAlone) {
  const std::vector<Image> want[2] = {Reference(0), Reference(1)};
  ASSERT_NE(want[0][0].rgb, want[1][0].rgb) << "the two layouts should look different";
  int mismatches[2] = {0, 0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t) {
    threads.emplace_back([&, t] {
      Simulator sim = MakeSim(t);
      auto r = Renderer::Create(sim.model(), kSize, kSize);
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      for (int k = 0; k < 60; ++k) {
        auto front = r->Render(sim.data(), "front");
        auto wrist = r->Render(sim.data(), "wrist");
        ASSERT_TRUE(front.ok() && wrist.ok());
        mismatches[t] += front->rgb != want[t][0].rgb;
        mismatches[t] += wrist->rgb != want[t][1].rgb;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(mismatches[0], 0);
  EXPECT_EQ(mismatches[1], 0);
}

TEST(Renderer, TwoOnOneThreadEachDrawItsOwnScene) {
  const std::vector<Image> want0 = Reference(0), want1 = Reference(1);
  Simulator sim0 = MakeSim(0), sim1 = MakeSim(1);
  auto r0 = Renderer::Create(sim0.model(), kSize, kSize);
  auto made = Renderer::Create(sim1.model(), kSize, kSize);  // now current on this thread
  ASSERT_TRUE(r0.ok() && made.ok());
  std::optional<Renderer> r1(std::move(made).value());
  for (int k = 0; k < 3; ++k) {
    auto a = r0->Render(sim0.data(), "front");
    auto b = r1->Render(sim1.data(), "front");
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->rgb, want0[0].rgb);
    EXPECT_EQ(b->rgb, want1[0].rgb);
  }
  r1.reset();  // destroys r1's context; r0 still renders
  auto again = r0->Render(sim0.data(), "wrist");
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->rgb, want0[1].rgb);
}

TEST(Renderer, RefusesToRenderOnAnotherThread) {
  Simulator sim = MakeSim(0);
  auto r = Renderer::Create(sim.model(), kSize, kSize);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  Status got;
  std::thread([&] { got = r->Render(sim.data(), "front").status(); }).join();
  EXPECT_EQ(got.code(), StatusCode::kInternal) << got.ToString();
  EXPECT_TRUE(r->Render(sim.data(), "front").ok());
}

}  // namespace
}  // namespace demian::sample
