// assets.h — the style and script of the page `demian view` writes (view.h), kept as data files
// beside the code (src/view/page.css, src/view/page.js) and compiled into the binary at build
// time (cmake/embed.cmake), so the page never depends on files found at run time.
// page.js is the page's only script: it reads nothing but the DOM and the URL fragment and
// filters the cards by task, aspect and state (view.h describes the DOM contract).
// Thread-safety: constant data.
#pragma once

#include <string_view>

namespace demian::view {

std::string_view PageCss();  // src/view/page.css, byte for byte
std::string_view PageJs();   // src/view/page.js, byte for byte

}  // namespace demian::view
