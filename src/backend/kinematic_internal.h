// kinematic_internal.h — wording helpers shared by the kinematic backend's .cc files.
//
// Not part of the public API; tests may use them. Every helper returns text that obeys the
// caption rules: no sentence terminator ('.', '!', '?') inside a phrase, so the sentence count
// of a caption is exactly the number of sentences the caller assembled.
//
// Thread-safety: pure functions.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "backend/kinematic.h"

namespace demian::backend::kinematic {

// Untrusted text (task, label, object names) made safe to embed in a caption: underscores become
// spaces, whitespace collapses, sentence terminators inside become commas, trailing punctuation
// and quotes are dropped, and the result is cut at a word boundary to at most max_chars.
std::string CleanPhrase(std::string_view text, size_t max_chars = 120);

// "a", "a and b", "a, b and c" (word lists) — or with oxford = true "a, b, and c" (clauses).
std::string JoinList(const std::vector<std::string>& items, bool oxford = false);

// "a cube", "an apple" (leaves phrases that already start with an article or a number alone).
std::string WithArticle(const std::string& noun);

// Upper-cases the first letter and makes sure the text ends with exactly one period.
std::string AsSentence(std::string text);

// The gerund form of an imperative label: "place the pear on the plate" -> "placing the pear on
// the plate"; single-word step names become noun phrases: "approach" -> "the approach".
std::string NeighbourPhrase(const std::string& label);

// Past participle of the verb that starts a joint word: "pans left" -> "panned left",
// "flexes" -> "flexed", "lifts" -> "lifted".
std::string PastParticiple(const std::string& word);

// The display name of a joint for a caption: "shoulder_pan" with word "pans left" -> "shoulder"
// (the word already says "pan"); "joint_3" -> "joint 3".
std::string JointDisplayName(const std::string& name, const std::string& word);

// Hands (kinematic_hands.cc): what DescribeMotion / DescribeArmPose return for an embodiment
// with `hands`. MotionPhase::words of the result start with "<side> hand".
Result<MotionSummary> DescribeHandMotion(const dataset::FrameData& frames, int64_t from, int64_t to,
                                         const dataset::Embodiment& embodiment, double fps, const DescribeOptions& options);
Result<ArmPoseSummary> DescribeHandPose(const dataset::FrameData& frames, int64_t from, int64_t to,
                                        const dataset::Embodiment& embodiment, double fps, const DescribeOptions& options);

}  // namespace demian::backend::kinematic
