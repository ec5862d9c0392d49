#ifndef CSSLAM_DATASETS_TEXT_PARSE_H_
#define CSSLAM_DATASETS_TEXT_PARSE_H_

#include <cstddef>
#include <string>

#include "datasets/pose_graph.h"

namespace csslam {

// Whole-token number parsing for csslam's text formats (g2o, the server-time trace,
// the session map's metadata): a token with anything after its number is refused.

// `token` in quotes for a message, cut to its first kMaxQuotedChars characters (and
// its length said) when longer: a hostile token is never echoed whole.
constexpr std::size_t kMaxQuotedChars = 80;
std::string QuoteToken(const std::string& token);

// A base-10 integer that fits a Key. On failure `error` says why, naming the token.
bool ParseId(const std::string& token, Key* id, std::string* error);
// A double as strtod reads it in the C locale (which csslam never changes); NaN and
// infinities are the caller's to refuse.
bool ParseReal(const std::string& token, double* value);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_TEXT_PARSE_H_
