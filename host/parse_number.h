// The one number parser of every tool option and every camera-spec field.
//
//   full string  the whole text is the number: no blanks, no trailing bytes ("12abc"),
//                no "0x", no "nan" / "inf"
//   declared     integers: an optional '-' (signed targets only) and decimal digits, so
//                "1e9", "1.0" and "+3" are not integers; reals: decimal notation with an
//                optional exponent ("1e9", "-0.5", ".5"), finite; bit masks (parse_mask
//                only): decimal digits or "0x" and hex digits
//   in range     [lo, hi] of the caller, which also keeps the value inside its C++ type
//                (parse_number<uint32_t> cannot wrap 4294967300 to 4)
//
// A failure says why in words that name the accepted form and range, e.g.
// "expected an integer in [0, 16]". Plain C library code: no allocation, no exceptions,
// so the ECU image (firmware/embedded/) links it too.
#pragma once
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "runtime/core/status.h"

namespace dtrt {

// false: *out unchanged and why[0..why_bytes) holds the reason.
bool parse_integer(const char* text, int64_t lo, int64_t hi, int64_t* out, char* why, size_t why_bytes);
bool parse_unsigned(const char* text, uint64_t lo, uint64_t hi, uint64_t* out, char* why, size_t why_bytes);
bool parse_real(const char* text, double lo, double hi, double* out, char* why, size_t why_bytes);

// The same for any arithmetic type T (range [lo, hi] given in T), with a Status:
// kInvalidArgument "WHAT 'TEXT': WHY" (TEXT with non-printable bytes shown as '?').
template <class T>
bool parse_number(const char* text, T lo, T hi, T* out, char* why, size_t why_bytes) {
  static_assert(std::is_arithmetic<T>::value, "parse_number: a number type");
  bool ok;
  if (std::is_floating_point<T>::value) {
    double v = 0;
    ok = parse_real(text, static_cast<double>(lo), static_cast<double>(hi), &v, why, why_bytes);
    if (ok) *out = static_cast<T>(v);
  } else if (std::is_signed<T>::value) {
    int64_t v = 0;
    ok = parse_integer(text, static_cast<int64_t>(lo), static_cast<int64_t>(hi), &v, why, why_bytes);
    if (ok) *out = static_cast<T>(v);
  } else {
    uint64_t v = 0;
    ok = parse_unsigned(text, static_cast<uint64_t>(lo), static_cast<uint64_t>(hi), &v, why, why_bytes);
    if (ok) *out = static_cast<T>(v);
  }
  return ok;
}

// A bit mask (dt-run --camera-valid 0x3b): decimal digits, or "0x" / "0X" and hex digits,
// the whole text, in [0, hi]. The one form that takes hex: a mask reads naturally in it,
// and the other parsers keep refusing "0x10" so that a count is never read as hex.
bool parse_mask(const char* text, uint64_t hi, uint64_t* out, char* why, size_t why_bytes);

// "WxH" (e.g. "640x360"): two integers as parse_unsigned reads them, w in [min_w, max],
// h in [min_h, max].
bool parse_size(const char* text, uint32_t min_w, uint32_t min_h, uint32_t max, uint32_t* w, uint32_t* h, char* why,
                size_t why_bytes);

Status number_status(const char* what, const char* text, const char* why);

template <class T>
Status parse_number(const char* what, const char* text, T lo, T hi, T* out) {
  char why[96];
  if (parse_number(text, lo, hi, out, why, sizeof why)) return Status::Ok();
  return number_status(what, text, why);
}

}  // namespace dtrt
