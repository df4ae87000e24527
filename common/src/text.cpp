// printable_text: see text.h.
#include "ttvla/common/text.h"

#include <algorithm>

namespace ttvla {

std::string printable_text(std::string_view text, size_t max_bytes) {
  std::string out;
  out.reserve(std::min(text.size(), max_bytes));
  size_t i = 0;
  while (i < text.size()) {
    const auto c = static_cast<unsigned char>(text[i]);
    // The length of the UTF-8 sequence starting here (0: not a valid start byte).
    const size_t n = c < 0x80 ? 1 : (c & 0xe0) == 0xc0 && c >= 0xc2 ? 2 : (c & 0xf0) == 0xe0 ? 3 : (c & 0xf8) == 0xf0 && c <= 0xf4 ? 4 : 0;
    bool valid = n > 0 && i + n <= text.size();
    for (size_t k = 1; valid && k < n; ++k) valid = (static_cast<unsigned char>(text[i + k]) & 0xc0) == 0x80;
    if (valid && n == 3) {  // no overlong forms, no surrogates
      const auto c1 = static_cast<unsigned char>(text[i + 1]);
      valid = !(c == 0xe0 && c1 < 0xa0) && !(c == 0xed && c1 >= 0xa0);
    }
    if (valid && n == 4) {  // no overlong forms, nothing past U+10FFFF
      const auto c1 = static_cast<unsigned char>(text[i + 1]);
      valid = !(c == 0xf0 && c1 < 0x90) && !(c == 0xf4 && c1 >= 0x90);
    }
    const std::string_view piece = !valid ? std::string_view("?")
                                   : n == 1 && (c < 0x20 || c == 0x7f) ? std::string_view(" ")
                                                                      : text.substr(i, n);
    if (out.size() + piece.size() > max_bytes) break;
    out += piece;
    i += valid ? n : 1;
  }
  return out;
}

}  // namespace ttvla
