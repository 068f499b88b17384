// kinematic_text.cc — wording: phrase hygiene, reasoning from structure, scene from metadata.

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "backend/kinematic.h"
#include "backend/kinematic_internal.h"
#include "common/text.h"

namespace demian::backend {
namespace kinematic {
namespace {

bool IsTerminator(char c) { return c == '.' || c == '!' || c == '?'; }
bool IsAsciiSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v'; }

std::vector<std::string> Words(const std::string& s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      cur += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    } else if (!cur.empty()) {
      out.push_back(cur);
      cur.clear();
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

bool IsVowel(char c) {
  c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return c == 'a' || c == 'e' || c == 'i' || c == 'o' || c == 'u';
}

}  // namespace

std::string CleanPhrase(std::string_view text, size_t max_chars) {
  std::string out;
  out.reserve(std::min(text.size(), max_chars + 8));
  for (size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (c == '_') c = ' ';
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = ' ';
    if (c == '"' || c == '\'' || c == '`') {
      // Quotes would fight with the single quotes the captions put around tasks; apostrophes
      // inside words ("robot's") are kept.
      bool inside_word = i > 0 && i + 1 < text.size() && std::isalpha(static_cast<unsigned char>(text[i - 1])) &&
                         std::isalpha(static_cast<unsigned char>(text[i + 1]));
      if (!(c == '\'' && inside_word)) continue;
    }
    if (IsTerminator(c)) {
      // A terminator that ends a sentence (followed by space or the end) would add a sentence
      // to the caption; one inside a token ("0.5", "v2.1") cannot, so it stays.
      bool boundary = i + 1 == text.size() || IsAsciiSpace(text[i + 1]) || IsTerminator(text[i + 1]);
      if (boundary) {
        while (i + 1 < text.size() && IsTerminator(text[i + 1])) ++i;
        if (i + 1 < text.size()) out += ',';
        continue;
      }
    }
    if (IsAsciiSpace(c)) {
      if (!out.empty() && out.back() != ' ') out += ' ';
      continue;
    }
    out += c;
  }
  auto trim_tail = [&out] {
    while (!out.empty() && (out.back() == ' ' || out.back() == ',' || out.back() == ';' || out.back() == ':' ||
                            out.back() == '-' || IsTerminator(out.back()))) {
      out.pop_back();
    }
  };
  trim_tail();
  while (!out.empty() && (out.front() == ' ' || out.front() == ',')) out.erase(out.begin());
  if (out.size() > max_chars) {
    size_t cut = out.rfind(' ', max_chars);
    out.resize(cut == std::string::npos || cut < max_chars / 2 ? max_chars : cut);
    trim_tail();
  }
  return out;
}

std::string JoinList(const std::vector<std::string>& items, bool oxford) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) {
    if (i > 0) {
      if (i + 1 == items.size()) {
        out += (oxford && items.size() > 2) ? ", and " : " and ";
      } else {
        out += ", ";
      }
    }
    out += items[i];
  }
  return out;
}

std::string WithArticle(const std::string& noun) {
  if (noun.empty()) return noun;
  std::vector<std::string> w = Words(noun);
  if (!w.empty()) {
    static const std::set<std::string> kDeterminers{"a", "an", "the", "some", "two", "three", "four", "several"};
    if (kDeterminers.count(w[0]) || std::isdigit(static_cast<unsigned char>(w[0][0]))) return noun;
  }
  return (IsVowel(noun[0]) ? "an " : "a ") + noun;
}

std::string AsSentence(std::string text) {
  while (!text.empty() && (text.back() == ' ' || IsTerminator(text.back()))) text.pop_back();
  size_t i = 0;
  while (i < text.size() && text[i] == ' ') ++i;
  text.erase(0, i);
  if (text.empty()) return text;
  text[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(text[0])));
  return text + ".";
}

namespace {

// Imperative verbs that start step labels, mapped to their -ing form. Irregular spellings are
// listed explicitly; the rest follow the e-drop rule.
std::string Gerund(const std::string& verb) {
  static const std::set<std::string> kDouble{"put", "drop", "grab", "stop", "cut", "dip", "tap", "set", "get", "hit",
                                             "pat", "tip", "flip", "slip", "plug", "tug", "rub", "run", "spin"};
  if (kDouble.count(verb)) return verb + verb.back() + "ing";
  if (verb.size() > 2 && verb.back() == 'e' && verb[verb.size() - 2] != 'e') return verb.substr(0, verb.size() - 1) + "ing";
  return verb + "ing";
}

bool IsStepVerb(const std::string& w) {
  static const std::set<std::string> kVerbs{
      "pick", "place", "put", "move", "open", "close", "push", "pull", "lift", "grasp", "grab", "reach", "turn",
      "press", "slide", "pour", "insert", "drop", "release", "rotate", "stack", "wipe", "take", "go", "navigate",
      "carry", "bring", "hold", "lower", "raise", "flip", "fold", "hang", "set", "transfer", "throw", "retrieve",
      "approach", "retreat", "return", "align", "twist", "unscrew", "screw", "plug", "unplug", "scoop", "stir",
      "cut", "hand", "give", "fetch", "get", "navigate", "transport", "deliver", "tap", "touch", "point"};
  return kVerbs.count(w) > 0;
}

}  // namespace

std::string NeighbourPhrase(const std::string& label) {
  std::string clean = CleanPhrase(label, 100);
  if (clean.empty()) return clean;
  std::string lower = Lower(clean);
  // A label with only one word that names a step ("approach", "grasp", "lift", "retreat").
  if (lower.find(' ') == std::string::npos && std::all_of(lower.begin(), lower.end(), [](char c) {
        return std::isalpha(static_cast<unsigned char>(c));
      })) {
    return "the " + lower;
  }
  size_t sp = lower.find(' ');
  std::string first = lower.substr(0, sp);
  if (IsStepVerb(first)) return Gerund(first) + lower.substr(sp);
  // Not an imperative ("gripper release", "the pear goes to the plate"): quote it instead.
  return "'" + clean + "'";
}

std::string PastParticiple(const std::string& word) {
  size_t sp = word.find(' ');
  std::string verb = word.substr(0, sp);
  std::string rest = sp == std::string::npos ? "" : word.substr(sp);
  // Third person singular back to the base form.
  std::string base = verb;
  if (base.size() > 3 && base.compare(base.size() - 3, 3, "ies") == 0) {
    base = base.substr(0, base.size() - 3) + "y";
  } else if (base.size() > 3 && base.compare(base.size() - 2, 2, "es") == 0 &&
             (base[base.size() - 3] == 's' || base[base.size() - 3] == 'x' || base[base.size() - 3] == 'z' ||
              (base.size() > 4 && (base.compare(base.size() - 4, 2, "sh") == 0 || base.compare(base.size() - 4, 2, "ch") == 0)))) {
    base = base.substr(0, base.size() - 2);
  } else if (base.size() > 2 && base.back() == 's' && base[base.size() - 2] != 's') {
    base.pop_back();
  }
  static const std::map<std::string, std::string> kIrregular{{"bend", "bent"}, {"swing", "swung"}, {"hold", "held"},
                                                             {"spin", "spun"}, {"turn", "turned"}, {"go", "gone"}};
  auto it = kIrregular.find(base);
  std::string participle;
  if (it != kIrregular.end()) {
    participle = it->second;
  } else if (!base.empty() && base.back() == 'e') {
    participle = base + "d";
  } else if (base.size() == 3 && !IsVowel(base[0]) && IsVowel(base[1]) && !IsVowel(base[2]) &&
             base[2] != 'w' && base[2] != 'x' && base[2] != 'y') {
    participle = base + base.back() + "ed";  // pan -> panned, tip -> tipped
  } else if (base.size() > 1 && base.back() == 'y' && !IsVowel(base[base.size() - 2])) {
    participle = base.substr(0, base.size() - 1) + "ied";
  } else {
    participle = base + "ed";
  }
  return participle + rest;
}

std::string JointDisplayName(const std::string& name, const std::string& word) {
  std::string clean = Lower(CleanPhrase(name, 60));
  // Drop a ".pos"-style suffix that survives from feature names ("shoulder_pan.pos").
  size_t dot = clean.find('.');
  if (dot != std::string::npos) clean = clean.substr(0, dot);
  std::vector<std::string> parts = Words(clean);
  if (parts.empty()) return "joint";
  std::vector<std::string> verb = Words(word);
  if (parts.size() > 1 && !verb.empty()) {
    const std::string& last = parts.back();
    // "pan" in "pans", "flex" in "flexes", "lift" in "lifts": the word says it already.
    if (verb[0].rfind(last, 0) == 0) parts.pop_back();
  }
  std::string out;
  for (size_t i = 0; i < parts.size(); ++i) out += (i ? " " : "") + parts[i];
  return out;
}

}  // namespace kinematic

using kinematic::AsSentence;
using kinematic::CleanPhrase;
using kinematic::JoinList;
using kinematic::NeighbourPhrase;
using kinematic::WithArticle;

namespace {

std::string NormaliseObjectName(const std::string& raw) {
  std::string s = kinematic::CleanPhrase(raw, 60);
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  // RoboCasa-style instance suffixes ("apple 1", "obj 2") are not part of the name.
  while (!s.empty() && (std::isdigit(static_cast<unsigned char>(s.back())) || s.back() == ' ')) s.pop_back();
  return s;
}

std::vector<std::string> Tokens(const std::string& s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      cur += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    } else if (!cur.empty()) {
      out.push_back(cur);
      cur.clear();
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

bool SameNoun(const std::string& a, const std::string& b) {
  if (a == b) return true;
  auto plural = [](const std::string& x, const std::string& y) {
    return y == x + "s" || y == x + "es" || (x.size() > 1 && x.back() == 'y' && y == x.substr(0, x.size() - 1) + "ies");
  };
  return plural(a, b) || plural(b, a);
}

// Distinct cleaned names, first occurrence order, empty ones dropped.
std::vector<std::string> DistinctNames(const std::vector<std::string>& raw, size_t limit) {
  std::vector<std::string> out;
  for (const std::string& r : raw) {
    std::string n = NormaliseObjectName(r);
    if (n.empty() || std::find(out.begin(), out.end(), n) != out.end()) continue;
    out.push_back(n);
    if (out.size() >= limit) break;
  }
  return out;
}

const std::set<std::string>& SurfaceWords() {
  static const std::set<std::string> k{"table", "counter", "countertop", "desk", "workbench", "bench", "tabletop"};
  return k;
}

// One thing of a recorded layout: demian sample's ep_meta.json "objects" / "fixture_list"
// entries {"name", "category", "color", "pos": [x, y, z]} (metres, robot base frame).
struct SceneItem {
  std::string name, category, color;
  std::optional<std::array<double, 3>> pos;
};

std::vector<SceneItem> LayoutItems(const nlohmann::json& raw, const char* key) {
  std::vector<SceneItem> out;
  if (!raw.is_object()) return out;
  auto it = raw.find(key);
  if (it == raw.end() || !it->is_array()) return out;
  auto text = [](const nlohmann::json& e, const char* k) {
    auto v = e.find(k);
    return v != e.end() && v->is_string() ? v->get<std::string>() : std::string();
  };
  for (const auto& e : *it) {
    if (!e.is_object()) continue;
    SceneItem item{text(e, "name"), text(e, "category"), text(e, "color"), std::nullopt};
    if (item.name.empty() && item.category.empty()) continue;
    if (auto p = e.find("pos"); p != e.end() && p->is_array() && p->size() == 3 &&
                                std::all_of(p->begin(), p->end(), [](const nlohmann::json& v) { return v.is_number(); })) {
      item.pos = std::array<double, 3>{(*p)[0].get<double>(), (*p)[1].get<double>(), (*p)[2].get<double>()};
    }
    out.push_back(std::move(item));
  }
  return out;
}

struct SceneLayout {
  std::vector<SceneItem> objects, fixtures;
  bool empty() const { return objects.empty() && fixtures.empty(); }
};

SceneLayout LayoutOf(const dataset::EpisodeMeta& m) { return {LayoutItems(m.raw, "objects"), LayoutItems(m.raw, "fixture_list")}; }

bool IsSurfaceItem(const SceneItem& item) {
  for (const std::string* text : {&item.category, &item.name})
    for (const std::string& t : Tokens(*text))
      if (SurfaceWords().count(t)) return true;
  return false;
}

// A layout item as a noun without article: its colour and category (else its cleaned name),
// "red cube"; the colour is not repeated when the name already says it ("blue cube").
std::string ItemNoun(const SceneItem& item) {
  std::string noun = NormaliseObjectName(item.category.empty() ? item.name : item.category);
  if (noun.empty()) noun = NormaliseObjectName(item.name);
  std::string color = NormaliseObjectName(item.color);
  auto tokens = Tokens(noun);
  if (!color.empty() && !noun.empty() && std::find(tokens.begin(), tokens.end(), color) == tokens.end())
    noun = color + " " + noun;
  return noun;
}

// Where a layout item is, seen from the robot: "near the robot on the left"; "" without a
// position.
std::string ItemPlace(const SceneItem& item, const KinematicOptions& options) {
  if (!item.pos) return "";
  const auto& p = *item.pos;
  std::string depth = p[0] < options.near_far_x ? "near the robot" : "far from the robot";
  std::string side = std::abs(p[1]) <= options.centre_band_y ? "in the middle" : p[1] > 0 ? "on the left" : "on the right";
  return depth + " " + side;
}

}  // namespace

std::string PickObject(const dataset::EpisodeMeta* metadata, const std::string& task) {
  if (metadata == nullptr) return "the object";
  std::vector<std::string> task_tokens = Tokens(task);
  // The best match among `names`: more matching words wins ("red cube" over "cube" for "the red
  // cube"), then the name the task mentions first, which is usually the one manipulated.
  auto best_of = [&](const std::vector<std::string>& names) {
    std::string best;
    int best_score = 0;
    size_t best_pos = SIZE_MAX;
    for (const std::string& name : names) {
      int score = 0;
      size_t first = SIZE_MAX;
      for (const std::string& t : Tokens(name)) {
        for (size_t i = 0; i < task_tokens.size(); ++i) {
          if (SameNoun(t, task_tokens[i])) {
            ++score;
            first = std::min(first, i);
            break;
          }
        }
      }
      if (score > best_score || (score == best_score && score > 0 && first < best_pos)) {
        best = name;
        best_score = score;
        best_pos = first;
      }
    }
    return best;
  };
  if (const SceneLayout layout = LayoutOf(*metadata); !layout.empty()) {
    // With colours known the caption can say which cube: "the red cube", not "the cube".
    std::vector<std::string> objects, fixtures;
    for (const auto& item : layout.objects) objects.push_back(ItemNoun(item));
    for (const auto& item : layout.fixtures)
      if (!IsSurfaceItem(item)) fixtures.push_back(ItemNoun(item));
    std::string best = best_of(objects);
    if (best.empty()) best = best_of(fixtures);
    if (!best.empty()) return "the " + best;
  }
  std::string best = best_of(DistinctNames(metadata->objects, 256));
  if (best.empty()) {
    // "open the drawer": the thing handled is a fixture. Support surfaces are never it.
    std::vector<std::string> fixtures;
    for (const std::string& f : DistinctNames(metadata->fixtures, 256)) {
      auto tokens = Tokens(f);
      if (std::none_of(tokens.begin(), tokens.end(), [](const std::string& t) { return SurfaceWords().count(t) > 0; })) {
        fixtures.push_back(f);
      }
    }
    best = best_of(fixtures);
  }
  return best.empty() ? "the object" : "the " + best;
}

std::string PickSurface(const dataset::EpisodeMeta* metadata) {
  if (metadata == nullptr) return "";
  for (const std::string& f : DistinctNames(metadata->fixtures, 256)) {
    for (const std::string& t : Tokens(f)) {
      if (SurfaceWords().count(t)) return "the " + (t == "countertop" ? std::string("counter") : t);
    }
  }
  return "";
}

namespace {

// The layout caption (EpisodeMeta::raw "objects" / "fixture_list"): the objects with their colours and
// places, then the other fixtures; one sentence each (folded into one when max_sentences is 1).
std::optional<std::string> DescribeLayout(const SceneLayout& m, int max_sentences, const KinematicOptions& options) {
  constexpr size_t kMaxListed = 6;
  std::string surface;
  std::vector<std::string> objects, fixtures;
  auto phrase = [&](const SceneItem& item) {
    std::string noun = ItemNoun(item);
    if (noun.empty()) return std::string();
    std::string place = ItemPlace(item, options);
    return WithArticle(noun) + (place.empty() ? "" : " " + place);
  };
  for (const auto& item : m.fixtures) {
    if (IsSurfaceItem(item) && surface.empty()) {
      surface = NormaliseObjectName(item.category.empty() ? item.name : item.category);
      if (surface == "countertop") surface = "counter";
      continue;
    }
    if (std::string p = phrase(item); !p.empty()) fixtures.push_back(p);
  }
  for (const auto& item : m.objects)
    if (std::string p = phrase(item); !p.empty()) objects.push_back(p);
  auto listed = [&](std::vector<std::string> items) {
    if (items.size() > kMaxListed) {
      size_t rest = items.size() - kMaxListed + 1;
      items.resize(kMaxListed - 1);
      items.push_back(std::to_string(rest) + " other items");
    }
    return JoinList(items, /*oxford=*/true);
  };
  const std::string lead = surface.empty() ? "The scene shows " : "The " + surface + " holds ";
  if (objects.empty() && fixtures.empty()) {
    if (surface.empty()) return std::nullopt;
    return AsSentence("The scene shows " + WithArticle(surface));
  }
  if (objects.empty()) return AsSentence(lead + listed(fixtures));
  std::string text = lead + listed(objects);
  if (fixtures.empty()) return AsSentence(text);
  if (max_sentences >= 2) return AsSentence(text) + " " + AsSentence("There are also " + listed(fixtures));
  return AsSentence(text + "; there are also " + listed(fixtures));
}

}  // namespace

std::optional<std::string> DescribeScene(const dataset::EpisodeMeta* metadata, int max_sentences,
                                         const KinematicOptions& options) {
  if (metadata == nullptr) return std::nullopt;
  if (const SceneLayout layout = LayoutOf(*metadata); !layout.empty()) {
    if (auto text = DescribeLayout(layout, max_sentences, options)) return text;
  }
  constexpr size_t kMaxListed = 6;
  std::vector<std::string> fixtures = DistinctNames(metadata->fixtures, 64);
  std::vector<std::string> objects = DistinctNames(metadata->objects, 64);
  std::string scene = CleanPhrase(metadata->scene, 80);
  {
    // Identifiers such as RoboCasa's "layout 0, style 0" say nothing a caption can use.
    static const std::set<std::string> kIdWords{"layout", "style", "id", "scene", "no", "number", "index", "seed"};
    auto words = Tokens(scene);
    bool informative = std::any_of(words.begin(), words.end(), [](const std::string& w) {
      return !kIdWords.count(w) && !std::all_of(w.begin(), w.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); });
    });
    if (!informative) scene.clear();
  }

  std::string surface;
  std::vector<std::string> others;
  for (const std::string& f : fixtures) {
    bool is_surface = false;
    for (const std::string& t : Tokens(f)) is_surface = is_surface || SurfaceWords().count(t) > 0;
    if (is_surface && surface.empty()) {
      surface = f;
    } else {
      others.push_back(f);
    }
  }
  auto listed = [&](const std::vector<std::string>& names) {
    std::vector<std::string> items;
    for (size_t i = 0; i < names.size() && i < kMaxListed; ++i) items.push_back(WithArticle(names[i]));
    if (names.size() > kMaxListed) {
      size_t rest = names.size() - kMaxListed;
      items.push_back(std::to_string(rest) + (rest == 1 ? " other item" : " other items"));
    }
    return JoinList(items);
  };

  std::string fixture_part;
  if (!surface.empty()) {
    fixture_part = WithArticle(surface);
    if (!others.empty()) fixture_part += " with " + listed(others);
  } else if (!others.empty()) {
    fixture_part = listed(others);
  }
  std::string object_part;
  if (!objects.empty()) {
    std::string verb = objects.size() == 1 ? " lies" : " lie";
    object_part = listed(objects) + (surface.empty() ? (objects.size() == 1 ? " is in view" : " are in view")
                                                     : verb + " on it");
  }

  std::string main;
  if (!fixture_part.empty() && !object_part.empty()) {
    main = "The scene shows " + fixture_part + "; " + object_part;
  } else if (!fixture_part.empty()) {
    main = "The scene shows " + fixture_part;
  } else if (!objects.empty()) {
    main = "The scene shows " + listed(objects);
  }
  if (main.empty()) {
    if (scene.empty()) return std::nullopt;
    return AsSentence("The scene is " + scene);
  }
  std::string text = AsSentence(main);
  if (!scene.empty() && max_sentences >= 2) text += " " + AsSentence("The setting is " + scene);
  return text;
}

std::string DescribeReasoning(const segment::Segment& segment, const std::vector<std::string>& episode_labels,
                              const std::vector<GripperEvent>* events, int max_sentences, const std::string& object) {
  const std::string thing = object.empty() ? std::string("the object") : object;
  std::string task = CleanPhrase(segment.task, 120);
  if (task.empty()) task = CleanPhrase(segment.label, 120);
  std::string quoted = task.empty() ? std::string("the task") : "'" + task + "'";

  const int count = std::max(1, segment.primitive_count);
  const int index = std::clamp(segment.primitive_index, 0, count - 1);
  bool closes = false, opens = false;
  if (events != nullptr) {
    for (GripperEvent e : *events) {
      closes = closes || e == GripperEvent::kCloses;
      opens = opens || e == GripperEvent::kOpens;
    }
  }

  std::string prev = segment.prev_label;
  std::string next = segment.next_label;
  if (prev.empty() && index > 0 && static_cast<size_t>(index) <= episode_labels.size()) prev = episode_labels[index - 1];
  if (next.empty() && static_cast<size_t>(index + 1) < episode_labels.size()) next = episode_labels[index + 1];
  std::string prev_phrase = index > 0 ? NeighbourPhrase(prev) : "";
  std::string next_phrase = index + 1 < count ? NeighbourPhrase(next) : "";

  std::string lead;
  if (count == 1) {
    lead = "The whole of " + quoted + " in one clip";
    if (closes && opens) {
      lead += ": the gripper takes hold of " + thing + " and later lets go";
    } else if (closes) {
      lead += ": the gripper takes hold of " + thing;
    } else if (opens) {
      lead += ": the gripper lets go of what it holds";
    }
    return AsSentence(lead);
  }
  bool first = index == 0, last = index == count - 1;
  if (events != nullptr) {
    if (closes) {
      lead = "Main manipulation of " + quoted;
    } else if (first) {
      lead = "Preparation and approach for " + quoted;
    } else if (last) {
      lead = opens ? "Release and retreat at the end of " + quoted : "Cleanup and retreat after " + quoted;
    } else if (opens) {
      lead = "Release step of " + quoted;
    } else {
      lead = "Intermediate step of " + quoted;
    }
  } else {
    lead = first ? "Preparation and approach for " + quoted
                 : last ? "Cleanup and retreat after " + quoted : "Main manipulation of " + quoted;
  }
  std::vector<std::string> relations;
  if (!prev_phrase.empty()) relations.push_back("follows " + prev_phrase);
  if (!next_phrase.empty()) relations.push_back("precedes " + next_phrase);
  if (relations.empty()) {
    std::string where = "step " + std::to_string(index + 1) + " of " + std::to_string(count);
    return AsSentence(lead + ", " + where);
  }
  (void)max_sentences;  // one sentence always fits
  return AsSentence(lead + ": it " + JoinList(relations));
}

}  // namespace demian::backend
