// html.h — escaping untrusted text (VLM captions, store strings) into HTML.
//
// Thread-safety: pure functions.
#pragma once

#include <string>

namespace demian::view {

// Text with &, <, >, " and ' replaced by entities, other control characters (except tab and
// newline) and DEL by spaces, and each byte that does not start a valid UTF-8 sequence
// (overlong forms and surrogates included) by U+FFFD; the result is valid UTF-8, safe in
// element text and in quoted attribute values.
std::string HtmlEscape(const std::string& text);

}  // namespace demian::view
