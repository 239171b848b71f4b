#include "host/safetensors.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "host/json.h"

namespace dtrt {
namespace {

using Bytes = std::vector<uint8_t>;

// A file from a raw header string and `data_size` bytes of data (values 0, 1, 2, ...).
Bytes make_file(const std::string& header, size_t data_size) {
  Bytes b(8);
  const uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) b[static_cast<size_t>(i)] = static_cast<uint8_t>(n >> (8 * i));
  b.insert(b.end(), header.begin(), header.end());
  for (size_t i = 0; i < data_size; ++i) b.push_back(static_cast<uint8_t>(i));
  return b;
}

Status parse_bytes(const Bytes& b) {
  SafetensorsFile f;
  return f.parse(b);
}

::testing::AssertionResult fails_with(const Bytes& b, StatusCode code, const std::string& text) {
  SafetensorsFile f;
  Status st = f.parse(b);
  if (st.ok()) return ::testing::AssertionFailure() << "parsed OK, expected: " << text;
  if (st.code != code)
    return ::testing::AssertionFailure() << "code " << status_code_name(st.code) << ": " << st.message;
  if (std::string(st.message).find(text) == std::string::npos)
    return ::testing::AssertionFailure() << "message \"" << st.message << "\" lacks \"" << text << "\"";
  if (!f.tensors().empty() || !f.metadata().empty())
    return ::testing::AssertionFailure() << "object not left empty after an error";
  return ::testing::AssertionSuccess();
}

const StatusCode kBad = StatusCode::kBadModelFile;

TEST(Safetensors, RoundTripInMemoryAndFile) {
  const float f32[6] = {1.5f, -2.0f, 3.25f, 0.0f, 1e-3f, 7.0f};
  const uint16_t bf16[4] = {0x3f80, 0x4000, 0xbf80, 0x0000};
  const int8_t i8[3] = {-128, 0, 127};
  const int64_t i64 = -1234567890123ll;
  const int32_t i32[2] = {7, -7};
  SafetensorsWriter w;
  w.add("b.weight", DType::kF32, {2, 3}, f32, sizeof f32);
  w.add("a.bf16", DType::kBF16, {4}, bf16, sizeof bf16);
  w.add("odd.i8", DType::kI8, {3}, i8, sizeof i8);
  w.add("scalar", DType::kI64, {}, &i64, sizeof i64);
  w.add("empty", DType::kU8, {0, 5}, nullptr, 0);
  w.add("ints", DType::kI32, {1, 2}, i32, sizeof i32);
  w.set_metadata("format", "pt");
  w.set_metadata("note", "quote \" and \\ and \n");

  Bytes bytes;
  ASSERT_TRUE(w.serialize(&bytes).ok());
  uint64_t hlen = 0;
  for (int i = 7; i >= 0; --i) hlen = (hlen << 8) | bytes[static_cast<size_t>(i)];
  EXPECT_EQ(hlen % 8, 0u) << "header padded to a multiple of 8";
  EXPECT_EQ(bytes[8], '{');

  auto check = [&](const SafetensorsFile& f) {
    ASSERT_EQ(f.tensors().size(), 6u);
    const char* order[] = {"b.weight", "a.bf16", "odd.i8", "scalar", "empty", "ints"};
    for (int i = 0; i < 6; ++i) EXPECT_EQ(f.tensors()[static_cast<size_t>(i)].name, order[i]);
    const SafeTensor* t = f.find("b.weight");
    ASSERT_NE(t, nullptr);
    EXPECT_EQ(t->dtype, DType::kF32);
    EXPECT_EQ(t->shape, (std::vector<int64_t>{2, 3}));
    ASSERT_EQ(t->nbytes, sizeof f32);
    EXPECT_EQ(std::memcmp(t->data, f32, sizeof f32), 0);
    EXPECT_EQ(reinterpret_cast<uintptr_t>(t->data) % 4, 0u) << "first tensor 8-aligned in the file";
    t = f.find("a.bf16");
    ASSERT_NE(t, nullptr);
    EXPECT_EQ(t->dtype, DType::kBF16);
    EXPECT_EQ(std::memcmp(t->data, bf16, sizeof bf16), 0);
    t = f.find("odd.i8");
    ASSERT_NE(t, nullptr);
    EXPECT_EQ(t->dtype, DType::kI8);
    EXPECT_EQ(std::memcmp(t->data, i8, sizeof i8), 0);
    t = f.find("scalar");
    ASSERT_NE(t, nullptr);
    EXPECT_TRUE(t->shape.empty());
    EXPECT_EQ(t->numel(), 1);
    int64_t v;
    std::memcpy(&v, t->data, 8);
    EXPECT_EQ(v, i64);
    t = f.find("empty");
    ASSERT_NE(t, nullptr);
    EXPECT_EQ(t->nbytes, 0u);
    EXPECT_EQ(t->dtype, DType::kU8);
    EXPECT_EQ(f.find("ints")->dtype, DType::kI32);
    EXPECT_EQ(f.find("missing"), nullptr);
    ASSERT_EQ(f.metadata().size(), 2u);
    EXPECT_EQ(f.metadata().at("format"), "pt");
    EXPECT_EQ(f.metadata().at("note"), "quote \" and \\ and \n");
  };

  SafetensorsFile mem;
  Status st = mem.parse(bytes);
  ASSERT_TRUE(st.ok()) << st.message;
  check(mem);
  SafetensorsFile moved = std::move(mem);  // the tensors still point into valid bytes
  check(moved);

  const std::string path = ::testing::TempDir() + "dt_safetensors_roundtrip.safetensors";
  st = w.write(path);
  ASSERT_TRUE(st.ok()) << st.message;
  SafetensorsFile disk;
  st = disk.open(path);
  ASSERT_TRUE(st.ok()) << st.message;
  check(disk);
  std::remove(path.c_str());
}

TEST(Safetensors, EmptyFileWithOnlyMetadata) {
  SafetensorsWriter w;
  Bytes b;
  ASSERT_TRUE(w.serialize(&b).ok());
  SafetensorsFile f;
  EXPECT_TRUE(f.parse(b).ok());
  EXPECT_TRUE(f.tensors().empty());
  SafetensorsFile g;
  ASSERT_TRUE(g.parse(make_file(R"({"__metadata__":{"a":"b"}})", 0)).ok());
  EXPECT_TRUE(g.tensors().empty());
  EXPECT_EQ(g.metadata().at("a"), "b");
}

TEST(Safetensors, TruncatedHeaderLength) {
  for (size_t n = 0; n < 8; ++n) EXPECT_TRUE(fails_with(Bytes(n, 0), kBad, "too short")) << n;
}

TEST(Safetensors, HeaderLengthPastEof) {
  Bytes b = make_file("{}", 0);
  b[0] = 200;  // claims 200 header bytes, has 2
  EXPECT_TRUE(fails_with(b, kBad, "header length 200 exceeds"));
  Bytes huge(16, 0xff);  // 2^64 - 1
  EXPECT_TRUE(fails_with(huge, kBad, "exceeds"));
  EXPECT_TRUE(fails_with(make_file("", 0), kBad, "empty header"));
}

TEST(Safetensors, BadJson) {
  EXPECT_TRUE(fails_with(make_file("{\"a\":", 0), kBad, "not valid JSON"));
  EXPECT_TRUE(fails_with(make_file("{\"a\":{}} trailing", 0), kBad, "not valid JSON"));
  EXPECT_TRUE(fails_with(make_file("{'a':1}", 0), kBad, "not valid JSON"));
  EXPECT_TRUE(fails_with(make_file(std::string(200, '['), 0), kBad, "nesting too deep"));
  EXPECT_TRUE(fails_with(make_file("[]", 0), kBad, "must be a JSON object"));
  EXPECT_TRUE(fails_with(make_file("{\"a\":[1,2]}", 0), kBad, "entry must be an object"));
}

TEST(Safetensors, OffsetsOutOfBounds) {
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})", 8), kBad,
                         "past the end of the data (8 bytes)"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"F32","shape":[1],"data_offsets":[8,4]}})", 8), kBad,
                         "begin > end"));
  EXPECT_TRUE(fails_with(
      make_file(R"({"w":{"dtype":"U8","shape":[1],"data_offsets":[18446744073709551615,18446744073709551616]}})", 8),
      kBad, "data_offsets"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"U8","shape":[1],"data_offsets":[0]}})", 8), kBad,
                         "[begin, end]"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"U8","shape":[1],"data_offsets":[-1,0]}})", 8), kBad,
                         "[begin, end]"));
}

TEST(Safetensors, OverlapGapAndTrailingBytes) {
  EXPECT_TRUE(fails_with(make_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                                   R"("b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
                                   12),
                         kBad, "overlap"));
  EXPECT_TRUE(fails_with(make_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                                   R"("b":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})",
                                   8),
                         kBad, "overlap"));
  EXPECT_TRUE(fails_with(make_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                                   R"("b":{"dtype":"F32","shape":[2],"data_offsets":[12,20]}})",
                                   20),
                         kBad, "unused bytes [8, 12)"));
  EXPECT_TRUE(fails_with(make_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", 12), kBad,
                         "4 bytes after the last tensor"));
  // Out of order in the header is fine as long as the data is tiled exactly.
  SafetensorsFile f;
  Status st = f.parse(make_file(R"({"b":{"dtype":"F32","shape":[1],"data_offsets":[8,12]},)"
                                R"("a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})",
                                12));
  ASSERT_TRUE(st.ok()) << st.message;
  EXPECT_EQ(f.tensors()[0].name, "b");
  EXPECT_EQ(f.find("b")->data, f.find("a")->data + 8);
}

TEST(Safetensors, ShapeBytesMismatch) {
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", 8), kBad,
                         "needs 12 bytes but data_offsets span 8"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"BF16","shape":[2,2],"data_offsets":[0,4]}})", 4), kBad,
                         "needs 8 bytes"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"F32","shape":[-1],"data_offsets":[0,4]}})", 4), kBad,
                         "non-negative integers"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"F32","shape":[2.5],"data_offsets":[0,4]}})", 4), kBad,
                         "non-negative integers"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"F32","shape":"4","data_offsets":[0,4]}})", 4), kBad,
                         "non-negative integers"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"F32","shape":[4294967296,4294967296,4],)"
                                   R"("data_offsets":[0,4]}})",
                                   4),
                         kBad, "too large"));
}

TEST(Safetensors, Dtypes) {
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"I16","shape":[2],"data_offsets":[0,4]}})", 4),
                         StatusCode::kUnsupported, "dtype I16 is not supported"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"F64","shape":[1],"data_offsets":[0,8]}})", 8),
                         StatusCode::kUnsupported, "F64"));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"Q4_K","shape":[1],"data_offsets":[0,1]}})", 1),
                         StatusCode::kUnsupported, "unknown dtype \"Q4_K\""));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":7,"shape":[1],"data_offsets":[0,1]}})", 1), kBad,
                         "must be a string"));
  const char* ok[] = {"F32", "BF16", "I8", "I32", "I64", "U8", "F16"};
  const DType want[] = {DType::kF32, DType::kBF16, DType::kI8, DType::kI32, DType::kI64, DType::kU8, DType::kF16};
  for (int i = 0; i < 7; ++i) {
    const uint32_t sz = dtype_traits(want[i]).bytes;
    SafetensorsFile f;
    Status st = f.parse(make_file(std::string(R"({"w":{"dtype":")") + ok[i] + R"(","shape":[1],"data_offsets":[0,)" +
                                      std::to_string(sz) + "]}}",
                                  sz));
    ASSERT_TRUE(st.ok()) << ok[i] << ": " << st.message;
    EXPECT_EQ(f.find("w")->dtype, want[i]);
  }
}

TEST(Safetensors, FieldsAndNames) {
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"U8","shape":[1],"data_offsets":[0,1]},)"
                                   R"("w":{"dtype":"U8","shape":[1],"data_offsets":[1,2]}})",
                                   2),
                         kBad, "duplicate tensor name \"w\""));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"shape":[1],"data_offsets":[0,1]}})", 1), kBad, "missing \"dtype\""));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"U8","data_offsets":[0,1]}})", 1), kBad, "missing \"shape\""));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"U8","shape":[1]}})", 1), kBad, "missing \"data_offsets\""));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"U8","shape":[1],"data_offsets":[0,1],"x":1}})", 1), kBad,
                         "unknown field \"x\""));
  EXPECT_TRUE(fails_with(make_file(R"({"w":{"dtype":"U8","dtype":"U8","shape":[1],"data_offsets":[0,1]}})", 1), kBad,
                         "duplicate field"));
  EXPECT_TRUE(fails_with(make_file(R"({"__metadata__":{"a":1}})", 0), kBad, "metadata \"a\" must be a string"));
  EXPECT_TRUE(fails_with(make_file(R"({"__metadata__":[]})", 0), kBad, "\"__metadata__\" must be an object"));
  EXPECT_TRUE(fails_with(make_file(R"({"__metadata__":{},"__metadata__":{}})", 0), kBad, "duplicate"));
  // Header padding with trailing spaces is accepted.
  EXPECT_TRUE(parse_bytes(make_file(R"({"w":{"dtype":"U8","shape":[1],"data_offsets":[0,1]}}     )", 1)).ok());
}

TEST(Safetensors, OpenErrors) {
  SafetensorsFile f;
  Status st = f.open("/nonexistent/dir/x.safetensors");
  EXPECT_EQ(st.code, StatusCode::kIoError);
  EXPECT_NE(std::string(st.message).find("cannot read safetensors file '/nonexistent/dir/x.safetensors': No such file"),
            std::string::npos) << st.message;
  st = f.open("/");
  EXPECT_EQ(st.code, StatusCode::kIoError);
  EXPECT_NE(std::string(st.message).find("not a regular file (a directory)"), std::string::npos) << st.message;
}

TEST(Safetensors, WriterErrors) {
  const float x[4] = {0, 1, 2, 3};
  {
    SafetensorsWriter w;
    w.add("x", DType::kF32, {3}, x, sizeof x);
    Bytes b;
    Status st = w.serialize(&b);
    EXPECT_EQ(st.code, StatusCode::kInvalidArgument);
    EXPECT_NE(std::string(st.message).find("needs 12 bytes, got 16"), std::string::npos) << st.message;
    EXPECT_FALSE(w.write(::testing::TempDir() + "dt_never_written.safetensors").ok());
  }
  {
    SafetensorsWriter w;
    w.add("x", DType::kF32, {4}, x, sizeof x);
    w.add("x", DType::kF32, {4}, x, sizeof x);
    Bytes b;
    EXPECT_NE(std::string(w.serialize(&b).message).find("duplicate"), std::string::npos);
  }
  {
    SafetensorsWriter w;
    w.add("__metadata__", DType::kF32, {4}, x, sizeof x);
    Bytes b;
    EXPECT_FALSE(w.serialize(&b).ok());
  }
  {
    SafetensorsWriter w;
    w.add("x", DType::kF32, {-4}, x, sizeof x);
    Bytes b;
    EXPECT_FALSE(w.serialize(&b).ok());
  }
  {
    SafetensorsWriter w;
    w.add("x", DType::kF32, {4}, nullptr, sizeof x);
    Bytes b;
    EXPECT_FALSE(w.serialize(&b).ok());
  }
  {
    SafetensorsWriter w;
    w.add("x", DType::kF32, {4}, x, sizeof x);
    EXPECT_EQ(w.write("/nonexistent/dir/x.safetensors").code, StatusCode::kIoError);
  }
}

// Mutated and truncated versions of a valid file: never crash, and anything accepted is in bounds.
TEST(Safetensors, MutationsNeverCrash) {
  const float f32[6] = {1, 2, 3, 4, 5, 6};
  const int8_t i8[5] = {1, 2, 3, 4, 5};
  SafetensorsWriter w;
  w.add("layer.0.weight", DType::kF32, {2, 3}, f32, sizeof f32);
  w.add("layer.0.q", DType::kI8, {5}, i8, sizeof i8);
  w.set_metadata("k", "v");
  Bytes good;
  ASSERT_TRUE(w.serialize(&good).ok());
  uint64_t s = 12345;
  auto rnd = [&]() {
    s += 0x9E3779B97F4A7C15ull;
    uint64_t z = s;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  };
  const char interesting[] = "{}[]\",:0123456789-eE.\\ ntfu";
  int accepted = 0;
  for (int iter = 0; iter < 20000; ++iter) {
    Bytes b = good;
    const int edits = 1 + static_cast<int>(rnd() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t at = static_cast<size_t>(rnd() % b.size());
      switch (rnd() % 4) {
        case 0: b[at] = static_cast<uint8_t>(rnd()); break;
        case 1: b[at] = static_cast<uint8_t>(interesting[rnd() % (sizeof interesting - 1)]); break;
        case 2: b.resize(at); break;
        default: b.insert(b.begin() + static_cast<long>(at), static_cast<uint8_t>(rnd())); break;
      }
      if (b.empty()) break;
    }
    SafetensorsFile f;
    Status st = f.parse(b);
    if (!st.ok()) {
      EXPECT_NE(st.message[0], '\0');
      continue;
    }
    ++accepted;
    const uint8_t* lo = nullptr;
    for (const SafeTensor& t : f.tensors()) {
      if (!lo || t.data < lo) lo = t.data;
      uint64_t sum = 0;
      for (size_t k = 0; k < t.nbytes; ++k) sum += t.data[k];  // touches every byte (ASan-checked)
      (void)sum;
    }
  }
  EXPECT_GT(accepted, 0);  // e.g. edits inside the data section
}

TEST(Json, ParserBasics) {
  JsonValue v;
  std::string err;
  ASSERT_TRUE(parse_json(R"( {"a": [1, -2.5e3, true, false, null], "s": "x\u00e9\ud83d\ude00\n", "o": {}} )", &v, &err))
      << err;
  ASSERT_TRUE(v.is_object());
  const JsonValue* a = v.get("a");
  ASSERT_TRUE(a && a->is_array() && a->items.size() == 5);
  EXPECT_EQ(a->items[0].number, 1.0);
  EXPECT_EQ(a->items[1].number, -2500.0);
  EXPECT_TRUE(a->items[2].is_bool() && a->items[2].boolean);
  EXPECT_TRUE(a->items[4].is_null());
  EXPECT_EQ(v.get("s")->text, "x\xc3\xa9\xf0\x9f\x98\x80\n");
  uint64_t u;
  EXPECT_TRUE(a->items[0].as_uint64(&u));
  EXPECT_FALSE(a->items[1].as_uint64(&u));
  int64_t i;
  EXPECT_FALSE(a->items[1].as_int64(&i));

  const char* bad[] = {"", "{", "[1,]", "{\"a\":1,}", "01", "1.", "-", "NaN", "Infinity", "\"\\x\"",
                       "\"\\ud800\"", "\"a\nb\"", "tru", "{\"a\":1 \"b\":2}", "1e999", "\"\xff\"",
                       "\"\xc0\x80\"", "{\"a\":1,\"a\":2}", "[1] [2]"};
  for (const char* b : bad) EXPECT_FALSE(parse_json(std::string(b), &v, &err)) << b;
  EXPECT_FALSE(parse_json("{\n  \"a\": x}", &v, &err));
  EXPECT_NE(err.find("line 2, column 8 (byte 9)"), std::string::npos) << err;

  EXPECT_EQ(json_number(0.1), "0.1");
  EXPECT_EQ(json_number(557.2235693404838), "557.2235693404838");
  EXPECT_EQ(json_quote("a\"\\\x01"), "\"a\\\"\\\\\\u0001\"");
}

}  // namespace
}  // namespace dtrt
