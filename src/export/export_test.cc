// export_test.cc — `demian export --format lerobot` against LeRobot's annotation contract:
// every parquet column of every data file is a declared feature of meta/info.json and every
// declared (non-video) feature is a column; language_persistent and language_events are declared
// as {"dtype": "language", "shape": [1], "names": null} and language_events is a list per frame.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <functional>
#include <set>

#include "testing/lerobot_test_dataset.h"
#include "export/lerobot_language.h"
#include "sql/duck.h"
#include "testing/testing.h"

namespace demian {
namespace {
namespace export_test {

namespace fs = std::filesystem;
using testing::RunDemian;
using testing::TempDir;

std::set<std::string> Columns(sql::Connection& con, const std::string& file) {
  std::set<std::string> out;
  auto t = con.Query("SELECT column_name FROM (DESCRIBE SELECT * FROM read_parquet(" + sql::Quote(file) + "))");
  EXPECT_TRUE(t.ok()) << file << ": " << t.status().ToString();
  if (t.ok())
    for (size_t r = 0; r < t->rows(); ++r) out.insert(t->String(0, r));
  return out;
}

// Writes the synthetic v3.0 dataset (with the given info.json edits), annotates it with the
// kinematic backend and exports it; returns the export directory ("" on failure).
std::string AnnotateAndExport(const TempDir& dir, const std::function<void(nlohmann::json&)>& edit_info = {}) {
  const fs::path ds = dir.path() / "ds";
  EXPECT_TRUE(dataset::testdata::WriteSyntheticV30(ds));
  if (edit_info) {
    auto info = nlohmann::json::parse(testing::ReadFile((ds / "meta/info.json").string()));
    edit_info(info);
    testing::WriteFile((ds / "meta/info.json").string(), info.dump(2));
  }
  auto a = RunDemian({"annotate", ds.string(), "--store", dir / "a.duckdb", "--strategy", "labels", "-q"});
  EXPECT_EQ(a.exit_code, 0) << a.err;
  const std::string out = dir / "export";
  auto e = RunDemian({"export", dir / "a.duckdb", "--format", "lerobot", "--out", out});
  EXPECT_EQ(e.exit_code, 0) << e.err;
  return e.exit_code == 0 ? out : "";
}

void ExpectContract(const std::string& out) {
  auto info = nlohmann::json::parse(testing::ReadFile(out + "/meta/info.json"), nullptr, false);
  ASSERT_TRUE(info.is_object());
  const nlohmann::json expected = {{"dtype", "language"}, {"shape", {1}}, {"names", nullptr}};
  for (const char* key : {"language_persistent", "language_events"}) {
    ASSERT_TRUE(info["features"].contains(key)) << key;
    EXPECT_EQ(info["features"][key], expected) << key;
  }
  std::set<std::string> declared;
  for (const auto& [key, f] : info["features"].items())
    if (f.value("dtype", "") != "video") declared.insert(key);  // videos live in mp4 files

  auto con = sql::Connection::Open("");
  ASSERT_TRUE(con.ok());
  int files = 0;
  for (const auto& e : fs::recursive_directory_iterator(out + "/data")) {
    if (e.path().extension() != ".parquet") continue;
    files++;
    const std::string file = e.path().string();
    const auto columns = Columns(*con, file);
    for (const auto& c : columns) EXPECT_TRUE(declared.count(c)) << file << ": column " << c << " is not a feature";
    for (const auto& f : declared) EXPECT_TRUE(columns.count(f)) << file << ": feature " << f << " is not a column";
    // language_events: a list on every row (empty: DeMiAn writes no events).
    auto ev = con->Query("SELECT count(*), count(*) FILTER (WHERE language_events IS NOT NULL AND "
                         "len(language_events) = 0), max(len(language_persistent)) FROM read_parquet(" +
                         sql::Quote(file) + ")");
    ASSERT_TRUE(ev.ok()) << ev.status().ToString();
    EXPECT_GT(ev->Int(0, 0), 0);
    EXPECT_EQ(ev->Int(1, 0), ev->Int(0, 0)) << file;
    EXPECT_GT(ev->Int(2, 0), 0) << file << ": no annotations on any frame";
    // Both language columns have LeRobot's element fields.
    auto types = con->Query("SELECT column_name, column_type FROM (DESCRIBE SELECT language_persistent, "
                            "language_events FROM read_parquet(" + sql::Quote(file) + "))");
    ASSERT_TRUE(types.ok());
    for (size_t r = 0; r < types->rows(); ++r)
      for (const char* field : {"role", "content", "style", "timestamp", "camera", "tool_calls"})
        EXPECT_NE(types->String(1, r).find(field), std::string::npos) << types->String(0, r) << " " << types->String(1, r);
  }
  EXPECT_EQ(files, 2);
}

TEST(ExportLeRobot, EveryColumnIsADeclaredFeatureAndBackInEveryDataFile) {
  TempDir dir("export");
  auto out = AnnotateAndExport(dir);
  ASSERT_FALSE(out.empty());
  ExpectContract(out);
  // The export still opens as a LeRobot dataset with the same frames.
  auto inspect = RunDemian({"inspect", out, "--json"});
  ASSERT_EQ(inspect.exit_code, 0) << inspect.err;
  EXPECT_EQ(nlohmann::json::parse(inspect.out)["frames"].get<int64_t>(), 45);
}

TEST(ExportLeRobot, SourceWithoutLanguageFeaturesGetsThemDeclared) {
  TempDir dir("export");
  // A source that never declared language_persistent (as most datasets do not).
  auto out = AnnotateAndExport(dir, [](nlohmann::json& info) { info["features"].erase("language_persistent"); });
  ASSERT_FALSE(out.empty());
  ExpectContract(out);
}

TEST(ExportLeRobot, DeclareLanguageFeaturesKeepsOtherKeysAndRefusesBadFiles) {
  TempDir dir("export");
  const std::string path = dir / "info.json";
  testing::WriteFile(path, R"({"fps": 10, "features": {"action": {"dtype": "float32", "shape": [2]},
                                "language_events": {"dtype": "string"}}})");
  ASSERT_TRUE(exporter::DeclareLanguageFeatures(path).ok());
  auto j = nlohmann::json::parse(testing::ReadFile(path));
  EXPECT_EQ(j["fps"], 10);
  EXPECT_EQ(j["features"]["action"]["shape"], nlohmann::json({2}));
  EXPECT_EQ(j["features"]["language_events"]["dtype"], "language");
  EXPECT_TRUE(j["features"]["language_events"]["names"].is_null());
  testing::WriteFile(path, "[1, 2]");
  EXPECT_EQ(exporter::DeclareLanguageFeatures(path).code(), StatusCode::kCorrupt);
  testing::WriteFile(path, R"({"features": 3})");
  EXPECT_EQ(exporter::DeclareLanguageFeatures(path).code(), StatusCode::kCorrupt);
  EXPECT_EQ(exporter::DeclareLanguageFeatures(dir / "none.json").code(), StatusCode::kNotFound);
  EXPECT_EQ(exporter::LanguageEventsColumn({"language_events"}), "");
  EXPECT_NE(exporter::LanguageEventsColumn({"action"}).find("AS language_events"), std::string::npos);
}

}  // namespace export_test
}  // namespace
}  // namespace demian
