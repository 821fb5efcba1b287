#pragma once

// Client text made safe to show: in a log line, a status message, an error naming a field.

#include <cstddef>
#include <string>
#include <string_view>

namespace grasp {

/// Every byte that is not printable ASCII (control characters, DEL, any byte of a UTF-8 sequence)
/// becomes `\xNN`, and the text is cut after `max_bytes` of input with `...(N bytes)` saying how
/// long it was.
[[nodiscard]] std::string SafeText(std::string_view text, std::size_t max_bytes);

}  // namespace grasp
