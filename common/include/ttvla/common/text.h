// Text from outside (a server's error, a peer's reason) made fit for a bounded message string:
// the contract's strings are printable UTF-8 (common/dds/src/validate.cpp), so a reason with a
// newline or cut inside a character would be refused and the reason lost with it.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace ttvla {

// `text` with control characters (newlines included) as spaces, bytes that are not UTF-8 as
// '?', cut at a character boundary to at most `max_bytes`.
std::string printable_text(std::string_view text, size_t max_bytes);

}  // namespace ttvla
