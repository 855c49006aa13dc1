// text.cpp — see ecoat/text.h.
#include "ecoat/text.h"

#include <new>

namespace ecoat {

std::string not_utf8(const std::string& text)
{
    std::string shown;
    bool bad = false;
    for (size_t k = 0; k < text.size();) {
        const auto c = static_cast<unsigned char>(text[k]);
        const size_t n = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xe ? 3 : (c >> 3) == 0x1e ? 4 : 0;
        bool ok = n > 0 && k + n <= text.size() && !(n == 2 && c < 0xc2) && c <= 0xf4;
        for (size_t j = 1; ok && j < n; ++j) ok = (static_cast<unsigned char>(text[k + j]) & 0xc0) == 0x80;
        if (ok && n > 2) {  // no overlong forms, no surrogates, nothing past U+10FFFF
            const auto d = static_cast<unsigned char>(text[k + 1]);
            ok = !(c == 0xe0 && d < 0xa0) && !(c == 0xed && d >= 0xa0) && !(c == 0xf0 && d < 0x90) &&
                 !(c == 0xf4 && d > 0x8f);
        }
        if (ok) {
            shown.append(text, k, n);
            k += n;
            continue;
        }
        static const char hex[] = "0123456789abcdef";
        shown += "\\x";
        shown += hex[c >> 4];
        shown += hex[c & 15];
        bad = true;
        ++k;
    }
    return bad ? shown : std::string();
}

std::string error_text(const std::exception& e)
{
    if (dynamic_cast<const std::bad_alloc*>(&e)) return "out of memory";
    std::string what = e.what();
    if (what.rfind("[json.exception.", 0) == 0)
        if (const size_t end = what.find("] "); end != std::string::npos) what.erase(0, end + 2);
    return what;
}

}  // namespace ecoat
