#include "host/parse_number.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace dtrt {

namespace {

bool is_digit(char c) { return c >= '0' && c <= '9'; }

// Decimal digits only, at least one, and a value that fits in 64 bits.
bool digits_value(const char* s, uint64_t* out) {
  if (!*s) return false;
  uint64_t v = 0;
  for (; *s; ++s) {
    if (!is_digit(*s)) return false;
    const uint64_t d = static_cast<uint64_t>(*s - '0');
    if (v > (UINT64_MAX - d) / 10) return false;
    v = v * 10 + d;
  }
  *out = v;
  return true;
}

// Hex digits only (no prefix), at least one, and a value that fits in 64 bits.
bool hex_value(const char* s, uint64_t* out) {
  if (!*s) return false;
  uint64_t v = 0;
  for (; *s; ++s) {
    const char c = *s;
    const int d = is_digit(c) ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
    if (d < 0 || v >> 60) return false;
    v = v << 4 | static_cast<uint64_t>(d);
  }
  *out = v;
  return true;
}

// "-?digits(.digits)?([eE][+-]?digits)?" with at least one digit before the exponent.
bool decimal_form(const char* s) {
  if (*s == '-' || *s == '+') ++s;
  int mantissa = 0;
  while (is_digit(*s)) ++s, ++mantissa;
  if (*s == '.') {
    ++s;
    while (is_digit(*s)) ++s, ++mantissa;
  }
  if (mantissa == 0) return false;
  if (*s == 'e' || *s == 'E') {
    ++s;
    if (*s == '-' || *s == '+') ++s;
    if (!is_digit(*s)) return false;
    while (is_digit(*s)) ++s;
  }
  return *s == '\0';
}

}  // namespace

bool parse_unsigned(const char* text, uint64_t lo, uint64_t hi, uint64_t* out, char* why, size_t why_bytes) {
  uint64_t v = 0;
  if (text && digits_value(text, &v) && v >= lo && v <= hi) {
    *out = v;
    return true;
  }
  std::snprintf(why, why_bytes, "expected an integer in [%llu, %llu]", static_cast<unsigned long long>(lo),
                static_cast<unsigned long long>(hi));
  return false;
}

bool parse_mask(const char* text, uint64_t hi, uint64_t* out, char* why, size_t why_bytes) {
  uint64_t v = 0;
  const bool hex = text && text[0] == '0' && (text[1] == 'x' || text[1] == 'X');
  if (text && (hex ? hex_value(text + 2, &v) : digits_value(text, &v)) && v <= hi) {
    *out = v;
    return true;
  }
  std::snprintf(why, why_bytes, "expected a bit mask in [0, 0x%llx] (decimal or 0x hex)",
                static_cast<unsigned long long>(hi));
  return false;
}

bool parse_integer(const char* text, int64_t lo, int64_t hi, int64_t* out, char* why, size_t why_bytes) {
  const bool negative = text && text[0] == '-';
  uint64_t mag = 0;
  bool ok = text && digits_value(text + (negative ? 1 : 0), &mag);
  int64_t v = 0;
  if (ok && negative) {
    ok = mag <= static_cast<uint64_t>(INT64_MAX) + 1;
    v = ok ? static_cast<int64_t>(0 - mag) : 0;
  } else if (ok) {
    ok = mag <= static_cast<uint64_t>(INT64_MAX);
    v = static_cast<int64_t>(mag);
  }
  if (ok && v >= lo && v <= hi) {
    *out = v;
    return true;
  }
  std::snprintf(why, why_bytes, "expected an integer in [%lld, %lld]", static_cast<long long>(lo),
                static_cast<long long>(hi));
  return false;
}

bool parse_real(const char* text, double lo, double hi, double* out, char* why, size_t why_bytes) {
  if (text && decimal_form(text)) {
    errno = 0;
    char* end = nullptr;
    const double v = std::strtod(text, &end);
    if (end && *end == '\0' && std::isfinite(v) && v >= lo && v <= hi) {
      *out = v;
      return true;
    }
  }
  std::snprintf(why, why_bytes, "expected a number in [%g, %g]", lo, hi);
  return false;
}

bool parse_size(const char* text, uint32_t min_w, uint32_t min_h, uint32_t max, uint32_t* w, uint32_t* h, char* why,
                size_t why_bytes) {
  char buf[48];
  const char* x = text ? std::strchr(text, 'x') : nullptr;
  uint64_t a = 0, b = 0;
  bool ok = x && static_cast<size_t>(x - text) < sizeof buf;
  if (ok) {
    std::memcpy(buf, text, static_cast<size_t>(x - text));
    buf[x - text] = '\0';
    ok = parse_unsigned(buf, min_w, max, &a, why, why_bytes) && parse_unsigned(x + 1, min_h, max, &b, why, why_bytes);
  }
  if (!ok) {
    std::snprintf(why, why_bytes, "expected WxH within %ux%u..%ux%u", min_w, min_h, max, max);
    return false;
  }
  *w = static_cast<uint32_t>(a), *h = static_cast<uint32_t>(b);
  return true;
}

Status number_status(const char* what, const char* text, const char* why) {
  char shown[64];
  size_t n = 0;
  for (const char* p = text ? text : ""; *p && n + 1 < sizeof shown; ++p)
    shown[n++] = static_cast<unsigned char>(*p) >= 0x20 && *p != 0x7f ? *p : '?';
  shown[n] = '\0';
  return make_status(StatusCode::kInvalidArgument, "%s '%s%s': %s", what, shown, text && text[n] ? "..." : "", why);
}

}  // namespace dtrt
