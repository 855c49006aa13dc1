// ecoat/text.h — text from outside (file names, table cells) checked before
// it reaches a manifest, a table or a message.
#pragma once

#include <string>

namespace ecoat {

/// Where `text` is not UTF-8 (stray bytes, overlong forms, surrogates,
/// nothing past U+10FFFF): the text with each stray byte shown as \xNN, so
/// that a message naming it can be printed and logged; else empty.
std::string not_utf8(const std::string& text);

}  // namespace ecoat
