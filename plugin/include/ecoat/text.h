// ecoat/text.h — text from outside (file names, table cells) checked before
// it reaches a manifest, a table or a message.
#pragma once

#include <exception>
#include <string>

namespace ecoat {

/// Where `text` is not UTF-8 (stray bytes, overlong forms, surrogates,
/// nothing past U+10FFFF): the text with each stray byte shown as \xNN, so
/// that a message naming it can be printed and logged; else empty.
std::string not_utf8(const std::string& text);

/// An exception's message for a user: a JSON library's without its
/// "[json.exception.parse_error.101] " tag, and "out of memory" for
/// std::bad_alloc.
std::string error_text(const std::exception& e);

}  // namespace ecoat
