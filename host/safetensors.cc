#include "host/safetensors.h"

#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>
#include <set>
#include <utility>

#include "host/json.h"
#include "host/output_file.h"
#include "host/regular_file.h"

namespace dtrt {

namespace {

// safetensors dtype names → ours. Everything else is kUnsupported.
bool dtype_from_name(const std::string& s, DType* out) {
  static const struct { const char* name; DType t; } kMap[] = {
      {"F32", DType::kF32}, {"BF16", DType::kBF16}, {"I8", DType::kI8},
      {"I32", DType::kI32}, {"I64", DType::kI64},   {"U8", DType::kU8},   {"F16", DType::kF16},
  };
  for (const auto& m : kMap)
    if (s == m.name) {
      *out = m.t;
      return true;
    }
  return false;
}

bool is_known_safetensors_dtype(const std::string& s) {
  static const char* const kOther[] = {"BOOL", "U16", "I16", "U32",      "F64",
                                       "U64",  "F8_E4M3", "F8_E5M2", "F8_E8M0", "F6_E2M3",
                                       "F6_E3M2", "F4", "U4", "I4", "C64"};
  for (const char* o : kOther)
    if (s == o) return true;
  return false;
}

std::string shape_text(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s += ", ";
    if (s.size() > 60) {
      s += "...";
      break;
    }
    s += std::to_string(shape[i]);
  }
  return s + "]";
}

#define ST_ERR(code, ...) make_status(code, "safetensors: " __VA_ARGS__)

// Through host/regular_file.h: a directory, FIFO or device is refused, the size is fstat's.
Status read_whole_file(const std::string& path, std::vector<uint8_t>* out) {
  return read_regular_file(path, out, UINT64_MAX, "safetensors file");
}

}  // namespace

// ---------------------------------------------------------------------------------------
// Reader

void SafetensorsFile::clear() {
  bytes_.clear();
  tensors_.clear();
  index_.clear();
  metadata_.clear();
}

Status SafetensorsFile::open(const std::string& path) {
  clear();
  try {
    std::vector<uint8_t> bytes;
    DTRT_RETURN_IF_ERROR(read_whole_file(path, &bytes));
    return parse(std::move(bytes));
  } catch (const std::exception& e) {
    clear();
    return ST_ERR(StatusCode::kIoError, "reading %s failed: %s", json_printable(path, 120).c_str(), e.what());
  }
}

Status SafetensorsFile::parse(std::vector<uint8_t> bytes) {
  clear();
  Status st;
  try {
    bytes_ = std::move(bytes);
    st = parse_impl();
  } catch (const std::exception& e) {
    st = ST_ERR(StatusCode::kBadModelFile, "parsing failed: %s", e.what());
  }
  if (!st.ok()) clear();
  return st;
}

const SafeTensor* SafetensorsFile::find(const std::string& name) const {
  auto it = index_.find(name);
  return it == index_.end() ? nullptr : &tensors_[it->second];
}

Status SafetensorsFile::parse_impl() {
  const StatusCode kBad = StatusCode::kBadModelFile;
  const size_t n = bytes_.size();
  if (n < 8)
    return ST_ERR(kBad, "file is %zu bytes, too short for the 8-byte header length", n);
  uint64_t hlen = 0;
  for (int i = 7; i >= 0; --i) hlen = (hlen << 8) | bytes_[static_cast<size_t>(i)];
  if (hlen > n - 8)
    return ST_ERR(kBad, "header length %llu exceeds the %zu bytes after the length field",
                  static_cast<unsigned long long>(hlen), n - 8);
  if (hlen > kSafetensorsMaxHeaderBytes)
    return ST_ERR(kBad, "header length %llu exceeds the limit of %llu bytes",
                  static_cast<unsigned long long>(hlen),
                  static_cast<unsigned long long>(kSafetensorsMaxHeaderBytes));
  if (hlen == 0) return ST_ERR(kBad, "empty header");

  JsonValue root;
  std::string jerr;
  JsonParseOptions opt;
  opt.allow_duplicate_keys = true;  // we report duplicates ourselves, with the tensor name
  if (!parse_json(reinterpret_cast<const char*>(bytes_.data() + 8), static_cast<size_t>(hlen), &root,
                  &jerr, opt))
    return ST_ERR(kBad, "header is not valid JSON: %s", jerr.c_str());
  if (!root.is_object())
    return ST_ERR(kBad, "header must be a JSON object, got %s", json_type_name(root.type));

  const uint8_t* data = bytes_.data() + 8 + hlen;
  const size_t data_size = n - 8 - static_cast<size_t>(hlen);
  struct Span {
    uint64_t begin, end;
    size_t tensor;
  };
  std::vector<Span> spans;
  std::set<std::string> names;
  bool have_metadata = false;

  for (size_t m = 0; m < root.keys.size(); ++m) {
    const std::string& key = root.keys[m];
    const JsonValue& val = root.items[m];
    const std::string pname = json_printable(key);
    if (key == "__metadata__") {
      if (have_metadata) return ST_ERR(kBad, "duplicate \"__metadata__\"");
      have_metadata = true;
      if (!val.is_object())
        return ST_ERR(kBad, "\"__metadata__\" must be an object of strings, got %s",
                      json_type_name(val.type));
      for (size_t k = 0; k < val.keys.size(); ++k) {
        if (!val.items[k].is_string())
          return ST_ERR(kBad, "metadata \"%s\" must be a string, got %s",
                        json_printable(val.keys[k]).c_str(), json_type_name(val.items[k].type));
        if (!metadata_.emplace(val.keys[k], val.items[k].text).second)
          return ST_ERR(kBad, "duplicate metadata key \"%s\"", json_printable(val.keys[k]).c_str());
      }
      continue;
    }
    if (!names.insert(key).second) return ST_ERR(kBad, "duplicate tensor name \"%s\"", pname.c_str());
    if (!val.is_object())
      return ST_ERR(kBad, "tensor \"%s\": entry must be an object, got %s", pname.c_str(),
                    json_type_name(val.type));
    const JsonValue* jdtype = nullptr;
    const JsonValue* jshape = nullptr;
    const JsonValue* joffs = nullptr;
    for (size_t k = 0; k < val.keys.size(); ++k) {
      const JsonValue** slot = nullptr;
      if (val.keys[k] == "dtype") slot = &jdtype;
      else if (val.keys[k] == "shape") slot = &jshape;
      else if (val.keys[k] == "data_offsets") slot = &joffs;
      else
        return ST_ERR(kBad, "tensor \"%s\": unknown field \"%s\"", pname.c_str(),
                      json_printable(val.keys[k], 32).c_str());
      if (*slot)
        return ST_ERR(kBad, "tensor \"%s\": duplicate field \"%s\"", pname.c_str(), val.keys[k].c_str());
      *slot = &val.items[k];
    }
    if (!jdtype) return ST_ERR(kBad, "tensor \"%s\": missing \"dtype\"", pname.c_str());
    if (!jshape) return ST_ERR(kBad, "tensor \"%s\": missing \"shape\"", pname.c_str());
    if (!joffs) return ST_ERR(kBad, "tensor \"%s\": missing \"data_offsets\"", pname.c_str());

    SafeTensor t;
    t.name = key;
    if (!jdtype->is_string())
      return ST_ERR(kBad, "tensor \"%s\": \"dtype\" must be a string", pname.c_str());
    if (!dtype_from_name(jdtype->text, &t.dtype)) {
      if (is_known_safetensors_dtype(jdtype->text))
        return ST_ERR(StatusCode::kUnsupported,
                      "tensor \"%s\": dtype %s is not supported (supported: F32, F16, BF16, I8, I32, I64, U8)",
                      pname.c_str(), jdtype->text.c_str());
      return ST_ERR(StatusCode::kUnsupported, "tensor \"%s\": unknown dtype \"%s\"", pname.c_str(),
                    json_printable(jdtype->text, 24).c_str());
    }
    if (!jshape->is_array())
      return ST_ERR(kBad, "tensor \"%s\": \"shape\" must be an array of non-negative integers",
                    pname.c_str());
    const uint64_t elem = dtype_traits(t.dtype).bytes;
    uint64_t expect = elem;  // bytes
    bool overflow = false;
    for (const JsonValue& d : jshape->items) {
      uint64_t v;
      if (!d.as_uint64(&v) || v > static_cast<uint64_t>(INT64_MAX))
        return ST_ERR(kBad, "tensor \"%s\": \"shape\" must be an array of non-negative integers",
                      pname.c_str());
      t.shape.push_back(static_cast<int64_t>(v));
      if (v != 0 && expect > UINT64_MAX / v) overflow = true;
      else expect *= v;
    }
    if (std::find(t.shape.begin(), t.shape.end(), int64_t{0}) != t.shape.end()) {
      overflow = false;  // an empty tensor is 0 bytes, whatever the other dimensions
      expect = 0;
    }
    if (overflow) return ST_ERR(kBad, "tensor \"%s\": shape %s is too large", pname.c_str(),
                                shape_text(t.shape).c_str());
    uint64_t b = 0, e = 0;
    if (!joffs->is_array() || joffs->items.size() != 2 || !joffs->items[0].as_uint64(&b) ||
        !joffs->items[1].as_uint64(&e))
      return ST_ERR(kBad, "tensor \"%s\": \"data_offsets\" must be [begin, end] non-negative integers",
                    pname.c_str());
    if (b > e)
      return ST_ERR(kBad, "tensor \"%s\": data_offsets [%llu, %llu] has begin > end", pname.c_str(),
                    static_cast<unsigned long long>(b), static_cast<unsigned long long>(e));
    if (e > data_size)
      return ST_ERR(kBad, "tensor \"%s\": data_offsets [%llu, %llu] are past the end of the data (%zu bytes)",
                    pname.c_str(), static_cast<unsigned long long>(b), static_cast<unsigned long long>(e),
                    data_size);
    if (e - b != expect)
      return ST_ERR(kBad, "tensor \"%s\": shape %s of %s needs %llu bytes but data_offsets span %llu",
                    pname.c_str(), shape_text(t.shape).c_str(), jdtype->text.c_str(),
                    static_cast<unsigned long long>(expect), static_cast<unsigned long long>(e - b));
    t.data = data + b;
    t.nbytes = static_cast<size_t>(e - b);
    spans.push_back({b, e, tensors_.size()});
    tensors_.push_back(std::move(t));
  }

  // The tensors must tile [0, data_size) exactly: no overlap, no hole, nothing after.
  std::sort(spans.begin(), spans.end(), [](const Span& x, const Span& y) {
    return x.begin != y.begin ? x.begin < y.begin : x.end < y.end;
  });
  uint64_t pos = 0;
  const Span* last = nullptr;  // the span that ends at pos
  for (const Span& s : spans) {
    if (s.begin < pos)
      return ST_ERR(kBad, "tensors \"%s\" and \"%s\" overlap (data_offsets [%llu, %llu] and [%llu, %llu])",
                    json_printable(tensors_[last->tensor].name, 40).c_str(),
                    json_printable(tensors_[s.tensor].name, 40).c_str(),
                    static_cast<unsigned long long>(last->begin), static_cast<unsigned long long>(last->end),
                    static_cast<unsigned long long>(s.begin), static_cast<unsigned long long>(s.end));
    if (s.begin > pos)
      return ST_ERR(kBad, "unused bytes [%llu, %llu) in the data before tensor \"%s\"",
                    static_cast<unsigned long long>(pos), static_cast<unsigned long long>(s.begin),
                    json_printable(tensors_[s.tensor].name).c_str());
    last = &s;
    pos = s.end;
  }
  if (pos != data_size)
    return ST_ERR(kBad, "%llu bytes after the last tensor (data is %zu bytes, tensors end at %llu)",
                  static_cast<unsigned long long>(data_size - pos), data_size,
                  static_cast<unsigned long long>(pos));

  for (size_t i = 0; i < tensors_.size(); ++i) index_.emplace(tensors_[i].name, i);
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------
// Writer

void SafetensorsWriter::add(const std::string& name, DType dtype, const std::vector<int64_t>& shape,
                            const void* data, size_t nbytes) {
  if (!error_.empty()) return;
  try {
    const std::string pname = json_printable(name);
    if (name == "__metadata__") {
      error_ = "tensor name \"__metadata__\" is reserved";
      return;
    }
    for (const Entry& e : entries_)
      if (e.name == name) {
        error_ = "duplicate tensor name \"" + pname + "\"";
        return;
      }
    if (!dtype_is_valid(static_cast<uint32_t>(dtype))) {
      error_ = "tensor \"" + pname + "\": invalid dtype";
      return;
    }
    uint64_t expect = dtype_traits(dtype).bytes;
    bool zero = false, overflow = false;
    for (int64_t d : shape) {
      if (d < 0) {
        error_ = "tensor \"" + pname + "\": negative dimension in shape " + shape_text(shape);
        return;
      }
      if (d == 0) zero = true;
      else if (expect > UINT64_MAX / static_cast<uint64_t>(d)) overflow = true;
      else expect *= static_cast<uint64_t>(d);
    }
    if (zero) expect = 0;
    if (overflow && !zero) {
      error_ = "tensor \"" + pname + "\": shape too large";
      return;
    }
    if (expect != nbytes) {
      error_ = "tensor \"" + pname + "\": shape " + shape_text(shape) + " of " + dtype_traits(dtype).name +
               " needs " + std::to_string(expect) + " bytes, got " + std::to_string(nbytes);
      return;
    }
    if (nbytes && !data) {
      error_ = "tensor \"" + pname + "\": null data";
      return;
    }
    Entry e;
    e.name = name;
    e.dtype = dtype;
    e.shape = shape;
    const uint8_t* p = static_cast<const uint8_t*>(data);
    if (nbytes) e.bytes.assign(p, p + nbytes);
    entries_.push_back(std::move(e));
  } catch (const std::exception& ex) {
    error_ = std::string("add failed: ") + ex.what();
  }
}

void SafetensorsWriter::set_metadata(const std::string& key, const std::string& value) {
  try {
    metadata_[key] = value;
  } catch (const std::exception& ex) {
    if (error_.empty()) error_ = std::string("set_metadata failed: ") + ex.what();
  }
}

Status SafetensorsWriter::serialize(std::vector<uint8_t>* out) const {
  if (!out) return ST_ERR(StatusCode::kInvalidArgument, "serialize: null output");
  if (!error_.empty()) return ST_ERR(StatusCode::kInvalidArgument, "%s", error_.c_str());
  try {
    std::string h = "{";
    bool first = true;
    if (!metadata_.empty()) {
      h += "\"__metadata__\":{";
      bool f2 = true;
      for (const auto& kv : metadata_) {
        if (!f2) h += ",";
        f2 = false;
        h += json_quote(kv.first) + ":" + json_quote(kv.second);
      }
      h += "}";
      first = false;
    }
    uint64_t off = 0;
    for (const Entry& e : entries_) {
      if (!first) h += ",";
      first = false;
      h += json_quote(e.name) + ":{\"dtype\":\"" + dtype_traits(e.dtype).name + "\",\"shape\":[";
      for (size_t i = 0; i < e.shape.size(); ++i) {
        if (i) h += ",";
        h += std::to_string(e.shape[i]);
      }
      h += "],\"data_offsets\":[" + std::to_string(off) + "," + std::to_string(off + e.bytes.size()) + "]}";
      off += e.bytes.size();
    }
    h += "}";
    while (h.size() % 8) h.push_back(' ');
    out->clear();
    out->reserve(8 + h.size() + static_cast<size_t>(off));
    const uint64_t hlen = h.size();
    for (int i = 0; i < 8; ++i) out->push_back(static_cast<uint8_t>(hlen >> (8 * i)));
    out->insert(out->end(), h.begin(), h.end());
    for (const Entry& e : entries_) out->insert(out->end(), e.bytes.begin(), e.bytes.end());
    return Status::Ok();
  } catch (const std::exception& ex) {
    out->clear();
    return ST_ERR(StatusCode::kInternal, "serialize failed: %s", ex.what());
  }
}

Status SafetensorsWriter::write(const std::string& path) const {
  std::vector<uint8_t> bytes;
  DTRT_RETURN_IF_ERROR(serialize(&bytes));
  return write_whole_file(path, bytes.data(), bytes.size());
}

}  // namespace dtrt
