// Rig plausibility at load (host/rig_file.h, issue 15): implausible focal lengths are
// errors; a principal point outside the image and a quaternion far from unit norm are
// warnings; a camera that sees no BEV cell is an error naming it; names with control
// bytes are escaped in messages; only safe names may become recording file names.
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "host/rig_file.h"
#include "runtime/core/config.h"

namespace dtrt {
namespace {

std::string one_camera(const std::string& name, const std::string& k, const std::string& rotation) {
  return "{\"name\":\"t\",\"cameras\":[{\"name\":\"" + name + "\",\"image_size\":[704,256],\"K\":" + k +
         ",\"translation\":[1.5,0,1.5],\"rotation\":" + rotation + "}]}";
}
const std::string kK = "[[500,0,352],[0,500,128],[0,0,1]]";
const std::string kForward = "[0.5,-0.5,0.5,-0.5]";  // optical axis along ego x

TEST(RigPlausibility, FocalLengthsMustGiveARealFieldOfView) {
  Rig rig;
  EXPECT_TRUE(parse_rig_json(one_camera("C", kK, kForward), &rig).ok());
  for (const char* k : {"[[0.5,0,352],[0,500,128],[0,0,1]]", "[[500,0,352],[0,1e7,128],[0,0,1]]"}) {
    const Status s = parse_rig_json(one_camera("C", k, kForward), &rig);
    ASSERT_FALSE(s.ok()) << k;
    EXPECT_NE(std::strstr(s.message, "field of view"), nullptr) << s.message;
  }
}

TEST(RigPlausibility, PrincipalPointAndQuaternionNormAreWarnings) {
  Rig rig;
  std::vector<std::string> w;
  ASSERT_TRUE(parse_rig_json(one_camera("C", "[[500,0,-40],[0,500,128],[0,0,1]]", "[1,-1,1,-1]"), &rig, &w).ok());
  ASSERT_EQ(w.size(), 2u);
  EXPECT_NE(w[0].find("principal point"), std::string::npos) << w[0];
  EXPECT_NE(w[1].find("norm 2"), std::string::npos) << w[1];
  w.clear();
  ASSERT_TRUE(parse_rig_json(one_camera("C", kK, "[0.5,-0.5,0.5,-0.5000001]"), &rig, &w).ok());
  EXPECT_TRUE(w.empty());  // within kRigQuaternionTolerance
}

TEST(RigPlausibility, ACameraThatSeesNoBevCellIsAnError) {
  ModelConfig cfg;
  ASSERT_TRUE(preset_config("tiny", &cfg));
  Rig rig;
  ASSERT_TRUE(parse_rig_json(one_camera("FRONT", kK, kForward), &rig).ok());
  cfg.n_cams = 1;
  EXPECT_TRUE(check_rig_sees_bev(cfg, rig).ok());
  // Optical axis straight up (camera z along ego z): nothing of the ground grid in view.
  ASSERT_TRUE(parse_rig_json(one_camera("SKY", kK, "[1,0,0,0]"), &rig).ok());
  const Status s = check_rig_sees_bev(cfg, rig);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::strstr(s.message, "camera 0 (SKY) sees no BEV cell"), nullptr) << s.message;
}

TEST(RigPlausibility, ControlBytesEscapedAndUnsafeFileNamesRefused) {
  Rig rig;
  ASSERT_TRUE(parse_rig_json(one_camera("A\\u001b[31mB", kK, kForward), &rig).ok());
  EXPECT_EQ(printable_name(rig.cams[0].name), "A\\x1b[31mB");
  const Status s = parse_rig_json(one_camera("A\\u001b[31mB", "[[500,0,352],[0,500,128],[0,0,2]]", kForward), &rig);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(std::strchr(s.message, '\x1b'), nullptr) << "a raw escape byte in: " << s.message;
  for (const char* bad : {"", "..", ".hidden", "a/b", "a b", "A\x1b", "CAM\\FRONT"}) EXPECT_FALSE(is_safe_file_name(bad)) << bad;
  for (const char* good : {"CAM_FRONT", "cam-2.left", "0"}) EXPECT_TRUE(is_safe_file_name(good)) << good;
}

}  // namespace
}  // namespace dtrt
