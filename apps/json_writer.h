#ifndef CSSLAM_APPS_JSON_WRITER_H_
#define CSSLAM_APPS_JSON_WRITER_H_

#include <cmath>
#include <iomanip>
#include <ostream>
#include <sstream>
#include <string>

namespace csslam {

// A minimal streaming JSON writer for the tools' outputs (the JSON contract of
// DESIGN.md). Commas are inserted automatically; non-finite numbers become null.
class JsonWriter {
 public:
  explicit JsonWriter(std::ostream* out) : out_(*out) { out_ << std::setprecision(10); }

  JsonWriter& BeginObject() { return Open('{'); }
  JsonWriter& EndObject() { return Close('}'); }
  JsonWriter& BeginArray() { return Open('['); }
  JsonWriter& EndArray() { return Close(']'); }

  JsonWriter& Key(const std::string& key) {
    Separate();
    out_ << Quote(key) << ": ";
    after_key_ = true;
    return *this;
  }
  JsonWriter& Value(double v) {
    Separate();
    if (std::isfinite(v)) {
      out_ << v;
    } else {
      out_ << "null";
    }
    return *this;
  }
  JsonWriter& Value(int v) { return Value(static_cast<long long>(v)); }
  JsonWriter& Value(long v) { return Value(static_cast<long long>(v)); }
  JsonWriter& Value(long long v) {
    Separate();
    out_ << v;
    return *this;
  }
  JsonWriter& Value(bool v) {
    Separate();
    out_ << (v ? "true" : "false");
    return *this;
  }
  JsonWriter& Value(const std::string& v) {
    Separate();
    out_ << Quote(v);
    return *this;
  }
  JsonWriter& Value(const char* v) { return Value(std::string(v)); }

  template <typename T>
  JsonWriter& Field(const std::string& key, const T& v) {
    return Key(key).Value(v);
  }

 private:
  JsonWriter& Open(char c) {
    Separate();
    out_ << c;
    first_ = true;
    return *this;
  }
  JsonWriter& Close(char c) {
    out_ << c;
    first_ = false;
    return *this;
  }
  void Separate() {
    if (after_key_) {
      after_key_ = false;
      return;
    }
    if (!first_) out_ << ", ";
    first_ = false;
  }
  static std::string Quote(const std::string& s) {
    std::ostringstream q;
    q << '"';
    for (const char c : s) {
      switch (c) {
        case '"': q << "\\\""; break;
        case '\\': q << "\\\\"; break;
        case '\n': q << "\\n"; break;
        case '\t': q << "\\t"; break;
        default:
          if (static_cast<unsigned char>(c) < 0x20) {
            q << "\\u" << std::hex << std::setw(4) << std::setfill('0') << int(c)
              << std::dec;
          } else {
            q << c;
          }
      }
    }
    q << '"';
    return q.str();
  }

  std::ostream& out_;
  bool first_ = true;
  bool after_key_ = false;
};

}  // namespace csslam

#endif  // CSSLAM_APPS_JSON_WRITER_H_
