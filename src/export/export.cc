#include "export/export.h"
#include "export/lerobot_language.h"

#include <filesystem>
#include <set>

#include "backend/backend.h"
#include "common/log.h"
#include "dataset/dataset.h"
#include "sql/duck.h"
#include "store/store.h"

namespace demian::exporter {

namespace fs = std::filesystem;
using sql::Quote;

namespace {

// A view `chosen(segment_id, aspect, status, text, grounding, backend, model)` with one row per
// (segment, aspect), following the store's rule (store::LatestAnnotationsSql; export.h).
Status CreateChosenView(sql::Connection& con, const ExportOptions& o) {
  return con.Execute("CREATE OR REPLACE TEMP VIEW chosen AS SELECT segment_id, aspect, status, text, grounding, "
                     "backend, model FROM (" +
                     store::LatestAnnotationsSql({o.backend, o.model}, "st.annotations") + ")");
}

std::string AspectStructSql() {
  std::string fields;
  for (const auto& a : backend::AllAspects()) {
    if (!fields.empty()) fields += ", ";
    fields += "'" + a + "': (SELECT {'text': c.text, 'status': c.status, 'grounding': c.grounding, "
              "'backend': c.backend, 'model': c.model} FROM chosen c WHERE c.segment_id = s.segment_id AND "
              "c.aspect = '" + a + "')";
  }
  return "{" + fields + "}";
}

Result<ExportSummary> ExportRecords(const ExportOptions& o) {
  DEMIAN_ASSIGN_OR_RETURN(auto st, store::Store::OpenReadOnly(o.store));
  auto& con = st.connection();
  DEMIAN_RETURN_IF_ERROR(CreateChosenView(con, o));
  std::string select =
      "SELECT s.segment_id, s.dataset_id, s.episode_index, s.from_frame, s.to_frame, s.task, s.label, " +
      AspectStructSql() + " AS annotations FROM st.segments s ORDER BY s.dataset_id, s.episode_index, s.from_frame";
  std::string fmt = o.format == "parquet" ? "FORMAT parquet" : "FORMAT json";
  auto parent = fs::path(o.out).parent_path();
  std::error_code ec;
  if (!parent.empty()) fs::create_directories(parent, ec);
  Status s = con.Execute("COPY (" + select + ") TO " + Quote(o.out) + " (" + fmt + ")");
  if (!s.ok()) return s.WithContext("writing " + o.out);
  ExportSummary sum;
  DEMIAN_ASSIGN_OR_RETURN(auto counts, con.Query("SELECT (SELECT count(*) FROM st.segments), (SELECT count(*) FROM chosen)"));
  sum.segments = counts.Int(0, 0);
  sum.annotations = counts.Int(1, 0);
  sum.files = 1;
  return sum;
}

Result<ExportSummary> ExportLeRobot(const ExportOptions& o) {
  DEMIAN_ASSIGN_OR_RETURN(auto st, store::Store::OpenReadOnly(o.store));
  auto& con = st.connection();
  DEMIAN_RETURN_IF_ERROR(CreateChosenView(con, o));
  std::string source = o.dataset;
  if (source.empty()) {
    DEMIAN_ASSIGN_OR_RETURN(auto roots, con.Query("SELECT DISTINCT dataset_root FROM st.segments"));
    if (roots.rows() != 1)
      return Status::InvalidArgument(o.store + " holds " + std::to_string(roots.rows()) +
                                     " datasets; pass --dataset to choose the source");
    source = roots.String(0, 0);
  }
  DEMIAN_ASSIGN_OR_RETURN(auto ds, dataset::Dataset::Open(source));
  const auto& info = ds->info();
  if (info.format != dataset::Format::kLeRobot)
    return Status::InvalidArgument(source + ": --format lerobot needs a LeRobot source dataset");
  fs::path src = info.root, out = o.out;
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_empty(out, ec))
    return Status::InvalidArgument("output directory exists and is not empty: " + out.string());
  if (fs::equivalent(src, out.parent_path().empty() ? fs::path(".") : out.parent_path(), ec) && out == src)
    return Status::InvalidArgument("output must differ from the source dataset");
  fs::create_directories(out, ec);
  if (ec) return Status::Io("cannot create " + out.string() + ": " + ec.message());

  // meta/ copied; videos linked file by file so users can delete the export safely.
  fs::copy(src / "meta", out / "meta", fs::copy_options::recursive, ec);
  if (ec) return Status::Io("copying " + (src / "meta").string() + ": " + ec.message());
  for (const char* extra : {"extras"}) {
    if (fs::exists(src / extra)) {
      fs::copy(src / extra, out / extra, fs::copy_options::recursive, ec);
      if (ec) return Status::Io("copying " + (src / extra).string() + ": " + ec.message());
    }
  }
  if (fs::exists(src / "videos")) {
    for (auto it = fs::recursive_directory_iterator(src / "videos"); it != fs::recursive_directory_iterator(); ++it) {
      fs::path rel = fs::relative(it->path(), src);
      if (it->is_directory()) fs::create_directories(out / rel, ec);
      else fs::create_symlink(fs::absolute(it->path()), out / rel, ec);
      if (ec) return Status::Io("linking " + it->path().string() + ": " + ec.message());
    }
  }

  // Segment language per frame range: one list per segment.
  double fps = info.fps > 0 ? info.fps : 1.0;
  DEMIAN_RETURN_IF_ERROR(con.Execute(
      "CREATE TEMP TABLE seg_lang AS SELECT s.episode_index, s.from_frame, s.to_frame, "
      "list({'role': 'assistant', 'content': c.text, 'style': c.aspect, "
      "'timestamp': CAST(s.from_frame / " + std::to_string(fps) + " AS FLOAT), 'camera': NULL::VARCHAR, "
      "'tool_calls': NULL::VARCHAR} ORDER BY c.aspect) AS items "
      "FROM st.segments s JOIN chosen c ON c.segment_id = s.segment_id "
      "WHERE c.status = 'ok' AND s.dataset_id = " + Quote(ds->id()) +
      " GROUP BY s.episode_index, s.from_frame, s.to_frame"));

  ExportSummary sum;
  for (auto it = fs::recursive_directory_iterator(src / "data"); it != fs::recursive_directory_iterator(); ++it) {
    if (!it->is_regular_file() || it->path().extension() != ".parquet") continue;
    fs::path rel = fs::relative(it->path(), src);
    fs::create_directories((out / rel).parent_path(), ec);
    DEMIAN_ASSIGN_OR_RETURN(auto cols, con.Query("SELECT name FROM parquet_schema(" + Quote(it->path().string()) + ")"));
    std::set<std::string> names;
    for (size_t r = 0; r < cols.rows(); ++r) names.insert(cols.String(0, r));
    // Episode-relative frame number: frame_index when present (v3), else position from `index`.
    std::string frame_expr = names.count("frame_index")
                                 ? "d.frame_index"
                                 : "(d.\"index\" - min(d.\"index\") OVER (PARTITION BY d.episode_index))";
    // The helper column, and an existing language_persistent column (replaced), stay out.
    std::string exclude = names.count("language_persistent") ? "__frame, language_persistent" : "__frame";
    std::string sql =
        "COPY (SELECT d.* EXCLUDE (" + exclude + "), COALESCE((SELECT l.items FROM seg_lang l "
        "WHERE l.episode_index = d.episode_index AND d.__frame >= l.from_frame AND d.__frame < l.to_frame LIMIT 1), "
        "[]) AS language_persistent" + LanguageEventsColumn(names) + " FROM (SELECT *, " + frame_expr +
        " AS __frame FROM read_parquet(" +
        Quote(it->path().string()) + ") d) d ORDER BY d.\"index\") TO " + Quote((out / rel).string()) +
        " (FORMAT parquet)";
    Status s = con.Execute(sql);
    if (!s.ok()) return s.WithContext("writing " + (out / rel).string());
    sum.files++;
  }
  DEMIAN_RETURN_IF_ERROR(DeclareLanguageFeatures((out / "meta" / "info.json").string()));
  DEMIAN_ASSIGN_OR_RETURN(auto counts, con.Query("SELECT count(*), COALESCE(sum(len(items)), 0) FROM seg_lang"));
  sum.segments = counts.Int(0, 0);
  sum.annotations = counts.Int(1, 0);
  return sum;
}

}  // namespace

Result<ExportSummary> Export(const ExportOptions& o) {
  if (o.out.empty()) return Status::InvalidArgument("--out is required");
  if (o.format == "jsonl" || o.format == "parquet") return ExportRecords(o);
  if (o.format == "lerobot") return ExportLeRobot(o);
  return Status::InvalidArgument("unknown export format '" + o.format + "' (jsonl, parquet, lerobot)");
}

}  // namespace demian::exporter
