#include "datasets/text_parse.h"

#include <cerrno>
#include <cstdlib>

namespace csslam {

std::string QuoteToken(const std::string& token) {
  if (token.size() <= kMaxQuotedChars) return "'" + token + "'";
  return "'" + token.substr(0, kMaxQuotedChars) + "...' (" + std::to_string(token.size()) +
         " characters)";
}

bool ParseId(const std::string& token, Key* id, std::string* error) {
  const char* begin = token.c_str();
  char* end = nullptr;
  errno = 0;
  const long long value = std::strtoll(begin, &end, 10);
  if (end == begin || end != begin + token.size()) {
    *error = "id " + QuoteToken(token) + " is not an integer";
    return false;
  }
  if (errno == ERANGE) {
    *error = "id " + QuoteToken(token) + " does not fit a 64-bit integer";
    return false;
  }
  *id = static_cast<Key>(value);
  return true;
}

bool ParseReal(const std::string& token, double* value) {
  char* end = nullptr;
  *value = std::strtod(token.c_str(), &end);
  return !token.empty() && end != nullptr && *end == '\0';
}

}  // namespace csslam
