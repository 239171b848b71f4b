// Tensor views (runtime/core/tensor.h) and status names (runtime/core/status.h): the small
// helpers every error message and every view goes through.
#include <gtest/gtest.h>

#include <string>
#include <utility>

#include "runtime/core/status.h"
#include "runtime/core/tensor.h"

namespace dtrt {
namespace {

TEST(TensorView, RowMajorStridesAndContiguity) {
  float buf[2 * 3 * 4 * 5];
  for (int nd = 1; nd <= 4; ++nd) {
    const int64_t d[4] = {2, 3, 4, 5};
    const TensorView v = make_view_f32(buf, d[0], nd > 1 ? d[1] : -1, nd > 2 ? d[2] : -1, nd > 3 ? d[3] : -1);
    ASSERT_EQ(v.ndim, nd);
    int64_t stride = 1;
    for (int i = nd - 1; i >= 0; --i) {
      EXPECT_EQ(v.shape[i], d[i]);
      EXPECT_EQ(v.strides[i], stride) << "dim " << i << " of " << nd;
      stride *= d[i];
    }
    EXPECT_EQ(v.numel(), stride);
    EXPECT_TRUE(v.is_contiguous());
  }
  TensorView t = make_view_f32(buf, 3, 4);
  std::swap(t.shape[0], t.shape[1]);  // a transposed view: strides (1, 4) for shape (4, 3)
  std::swap(t.strides[0], t.strides[1]);
  EXPECT_FALSE(t.is_contiguous());
  TensorView one = make_view_f32(buf, 1, 6);
  one.strides[0] = 99;  // the stride of a size-1 dimension is never used
  EXPECT_TRUE(one.is_contiguous());
  TensorView gap = make_view_f32(buf, 2, 6);
  gap.strides[0] = 8;  // rows padded to 8
  EXPECT_FALSE(gap.is_contiguous());
}

TEST(Status, EveryCodeHasItsNameAndMessagesStartWithIt) {
  const std::pair<StatusCode, const char*> names[] = {
      {StatusCode::kOk, "ok"}, {StatusCode::kInvalidArgument, "invalid argument"},
      {StatusCode::kBadModelFile, "bad model file"}, {StatusCode::kShapeMismatch, "shape mismatch"},
      {StatusCode::kMissingTensor, "missing tensor"}, {StatusCode::kBadRig, "bad rig"},
      {StatusCode::kArenaTooSmall, "arena too small"}, {StatusCode::kUnsupported, "unsupported"},
      {StatusCode::kIoError, "i/o error"}, {StatusCode::kInternal, "internal error"}};
  for (const auto& [code, name] : names) {
    EXPECT_STREQ(status_code_name(code), name);
    EXPECT_EQ(std::string(make_status(code, "x %d", 7).message), std::string(name) + ": x 7");
  }
  EXPECT_STREQ(status_code_name(static_cast<StatusCode>(99)), "unknown");
  // A message longer than the fixed buffer is cut, still terminated.
  const std::string longer(400, 'a');
  const Status st = make_status(StatusCode::kInternal, "%s", longer.c_str());
  EXPECT_EQ(std::string(st.message).size(), sizeof st.message - 1);
}

}  // namespace
}  // namespace dtrt
