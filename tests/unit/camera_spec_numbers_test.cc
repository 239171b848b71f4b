// Every number inside a camera source spec is read whole and range-checked
// (firmware/camera_spec.cc through host/parse_number.h; issue 15): nothing wraps, nothing
// trails, nothing is half-read — "size=4294967300x2" used to become 4x2.
#include <gtest/gtest.h>

#include <cstring>

#include "firmware/camera_spec.h"

namespace dtrt {
namespace {

TEST(CameraSpecNumbers, EveryFieldIsReadWholeAndInRange) {
  const char* bad[] = {
      "synthetic,size=4294967300x2", "synthetic,size=64x4294967298", "synthetic,size=0x0", "synthetic,size=64x",
      "synthetic,size=x64", "synthetic,size=64x64x", "synthetic,size=64x64 ", "synthetic,size=1e3x64",
      "synthetic,size=-64x64", "synthetic,size=16385x64", "synthetic,fps=0", "synthetic,fps=1001", "synthetic,fps=+5",
      "synthetic,fps= 5", "synthetic,fps=5.0", "synthetic,fps=0x10", "synthetic,seed=-1",
      "synthetic,seed=18446744073709551616", "synthetic,seed=1e3", "synthetic,stall_after=12abc",
      "synthetic,stall_after=99999999999999999999", "v4l2:/dev/video0,buffers=1", "v4l2:/dev/video0,buffers=33",
      "v4l2:/dev/video0,buffers=4x", "replay:x.dtraw,loop=2", "replay:x.dtraw,loop=-0", "replay:x.dtraw,loop=01x",
      "synthetic,fmt=yuyv2", "synthetic,fmt=",
  };
  for (const char* spec : bad) {
    CameraSpec s;
    const Status st = parse_camera_spec(spec, &s);
    EXPECT_FALSE(st.ok()) << spec << " was accepted";
    EXPECT_NE(std::strstr(st.message, spec), nullptr) << "the message quotes the spec: " << st.message;
  }
  CameraSpec s;
  ASSERT_TRUE(parse_camera_spec("synthetic,size=16384x16384,fps=1000,seed=18446744073709551615,stall_after=0", &s).ok());
  EXPECT_EQ(s.width, 16384u);
  EXPECT_EQ(s.seed, UINT64_MAX);
  EXPECT_TRUE(s.have_stall);
  EXPECT_EQ(s.stall_after, 0u);
}

}  // namespace
}  // namespace dtrt
