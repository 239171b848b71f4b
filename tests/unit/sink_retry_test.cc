// A failing sink's back-off (firmware/sink_retry.h): retried 1, 2, 4, … sets after its
// latest failure, at most kMaxSinkBackoff; the first success resets it.
#include "firmware/sink_retry.h"

#include <gtest/gtest.h>

namespace dtrt {
namespace {

TEST(SinkRetry, BacksOffExponentiallyAndResetsOnSuccess) {
  SinkRetry r;
  const Status err = make_status(StatusCode::kIoError, "disk full");
  long tried[12], n = 0;
  for (long set = 0; set < 200 && n < 12; ++set) {
    if (!r.due(set)) {
      r.skipped_one();
      continue;
    }
    tried[n++] = set;
    r.failed(set, err);
  }
  const long want[9] = {0, 1, 3, 7, 15, 31, 63, 127, 191};  // then every kMaxSinkBackoff sets
  ASSERT_EQ(n, 9);
  for (int i = 0; i < 9; ++i) EXPECT_EQ(tried[i], want[i]) << i;
  EXPECT_EQ(r.failures, 9u);
  EXPECT_TRUE(r.due(255));
  r.succeeded();
  EXPECT_EQ(r.consecutive, 0u);
  EXPECT_TRUE(r.due(256));
  EXPECT_EQ(r.published, 1u);
  EXPECT_STREQ(r.last_error.message, err.message);
}

}  // namespace
}  // namespace dtrt
