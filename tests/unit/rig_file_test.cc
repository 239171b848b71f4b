#include "host/rig_file.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>

namespace dtrt {
namespace {

const char* kRigPath = "firmware/rigs/nuscenes6.json";

std::string camera_json(const std::string& name, const std::string& k = "[[500,0,352],[0,500,128],[0,0,1]]",
                        const std::string& extra = "") {
  return "{\"name\":\"" + name + "\",\"image_size\":[704,256],\"K\":" + k +
         ",\"translation\":[1.5,0,1.5],\"rotation\":[0.5,-0.5,0.5,-0.5]" + extra + "}";
}

std::string rig_json(const std::string& cameras) { return "{\"name\":\"test\",\"cameras\":[" + cameras + "]}"; }

std::string three_cams(const std::string& third) {
  return rig_json(camera_json("CAM_FRONT") + "," + camera_json("CAM_LEFT") + "," + third);
}

::testing::AssertionResult rig_fails(const std::string& text, const std::string& expect) {
  Rig rig;
  std::memset(&rig, 0x5a, sizeof rig);
  Status st = parse_rig_json(text, &rig);
  if (st.ok()) return ::testing::AssertionFailure() << "parsed OK, expected: " << expect;
  if (st.code != StatusCode::kBadRig)
    return ::testing::AssertionFailure() << "code " << status_code_name(st.code) << ": " << st.message;
  if (std::string(st.message).find(expect) == std::string::npos)
    return ::testing::AssertionFailure() << "message \"" << st.message << "\" lacks \"" << expect << "\"";
  if (rig.n_cams != 0x5a5a5a5au) return ::testing::AssertionFailure() << "output written on error";
  return ::testing::AssertionSuccess();
}

TEST(RigFile, Nuscenes6Loads) {
  Rig rig;
  Status st = load_rig_file(kRigPath, &rig);
  ASSERT_TRUE(st.ok()) << st.message << " (tests run from the repo root)";
  EXPECT_STREQ(rig.name, "nuscenes6");
  ASSERT_EQ(rig.n_cams, 6u);
  const char* names[] = {"CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT"};
  for (int c = 0; c < 6; ++c) {
    const RigCamera& cam = rig.cams[c];
    EXPECT_STREQ(cam.name, names[c]);
    EXPECT_EQ(cam.width, 704u);
    EXPECT_EQ(cam.height, 256u);
    EXPECT_STREQ(cam.source, "synthetic");
    EXPECT_EQ(cam.K[6], 0.0);
    EXPECT_EQ(cam.K[7], 0.0);
    EXPECT_EQ(cam.K[8], 1.0);
    const double qn = std::sqrt(cam.rotation[0] * cam.rotation[0] + cam.rotation[1] * cam.rotation[1] +
                                cam.rotation[2] * cam.rotation[2] + cam.rotation[3] * cam.rotation[3]);
    EXPECT_NEAR(qn, 1.0, 1e-9);
  }
  const RigCamera& f = rig.cams[0];
  EXPECT_DOUBLE_EQ(f.K[0], 1266.417203046554 * 0.44);
  EXPECT_DOUBLE_EQ(f.K[4], 1266.417203046554 * 0.44);
  EXPECT_DOUBLE_EQ(f.K[2], 816.2670197447984 * 0.44);
  EXPECT_DOUBLE_EQ(f.K[5], 491.50706579294757 * 0.44 - 140.0);
  EXPECT_EQ(f.translation[0], 1.70079118954);
  EXPECT_EQ(f.translation[1], 0.0159456324149);
  EXPECT_EQ(f.translation[2], 1.51095763913);
  EXPECT_EQ(f.rotation[0], 0.4998015430569128);
  EXPECT_EQ(f.rotation[3], -0.49737083824542755);
  EXPECT_DOUBLE_EQ(rig.cams[3].K[0], 809.2209905677063 * 0.44);  // CAM_BACK's wider lens
}

TEST(RigFile, RoundTripThroughJson) {
  Rig a;
  ASSERT_TRUE(load_rig_file(kRigPath, &a).ok());
  std::strcpy(a.cams[1].source, "v4l2:/dev/video1");
  a.cams[2].K[1] = 0.25;  // skew survives too
  Rig b;
  Status st = parse_rig_json(rig_to_json(a), &b);
  ASSERT_TRUE(st.ok()) << st.message << "\n" << rig_to_json(a);
  EXPECT_STREQ(a.name, b.name);
  ASSERT_EQ(a.n_cams, b.n_cams);
  for (uint32_t c = 0; c < a.n_cams; ++c) {
    EXPECT_STREQ(a.cams[c].name, b.cams[c].name);
    EXPECT_STREQ(a.cams[c].source, b.cams[c].source);
    EXPECT_EQ(a.cams[c].width, b.cams[c].width);
    EXPECT_EQ(a.cams[c].height, b.cams[c].height);
    for (int i = 0; i < 9; ++i) EXPECT_EQ(a.cams[c].K[i], b.cams[c].K[i]);  // bit-exact
    for (int i = 0; i < 3; ++i) EXPECT_EQ(a.cams[c].translation[i], b.cams[c].translation[i]);
    for (int i = 0; i < 4; ++i) EXPECT_EQ(a.cams[c].rotation[i], b.cams[c].rotation[i]);
  }
}

TEST(RigFile, MinimalAndDefaults) {
  Rig rig;
  Status st = parse_rig_json(rig_json(camera_json("CAM_FRONT")), &rig);
  ASSERT_TRUE(st.ok()) << st.message;
  EXPECT_EQ(rig.n_cams, 1u);
  EXPECT_STREQ(rig.cams[0].source, "synthetic");
  EXPECT_EQ(rig.cams[0].K[0], 500.0);
  st = parse_rig_json(rig_json(camera_json("C", "[[500,0,352],[0,500,128],[0,0,1]]", ",\"source\":\"file:x.yuv\"")), &rig);
  ASSERT_TRUE(st.ok()) << st.message;
  EXPECT_STREQ(rig.cams[0].source, "file:x.yuv");
  // Eight cameras is the maximum and fine.
  std::string cams;
  for (int i = 0; i < 8; ++i) cams += (i ? "," : "") + camera_json("C" + std::to_string(i));
  EXPECT_TRUE(parse_rig_json(rig_json(cams), &rig).ok());
  EXPECT_EQ(rig.n_cams, 8u);
}

TEST(RigFile, CameraErrorsNameTheCamera) {
  EXPECT_TRUE(rig_fails(three_cams(camera_json("CAM_BACK", "[[1,0,2],[0,1,2]]")),
                        "camera 2 (CAM_BACK): K must be 3x3 numbers"));
  EXPECT_TRUE(rig_fails(three_cams(camera_json("CAM_BACK", "[[1,0,2],[0,1,2],[0,0]]")), "K must be 3x3 numbers"));
  EXPECT_TRUE(rig_fails(three_cams(camera_json("CAM_BACK", "[[1,0,2],[0,1,2],[0,0,\"1\"]]")),
                        "K must be 3x3 numbers"));
  EXPECT_TRUE(rig_fails(three_cams(camera_json("CAM_BACK", "[1,0,2,0,1,2,0,0,1]")), "K must be 3x3 numbers"));
  EXPECT_TRUE(rig_fails(three_cams(camera_json("CAM_BACK", "[[500,0,352],[0,500,128],[0,1,1]]")),
                        "camera 2 (CAM_BACK): K must have last row [0, 0, 1]"));
  EXPECT_TRUE(rig_fails(three_cams(camera_json("CAM_BACK", "[[-500,0,352],[0,500,128],[0,0,1]]")),
                        "fx and fy must be positive"));
  EXPECT_TRUE(rig_fails(three_cams(R"({"name":"CAM_BACK","image_size":[704,256],)"
                                   R"("translation":[0,0,0],"rotation":[1,0,0,0]})"),
                        "camera 2 (CAM_BACK): missing \"K\""));
  EXPECT_TRUE(rig_fails(three_cams(R"({"name":"CAM_BACK","image_size":[704,256],"K":[[1,0,0],[0,1,0],[0,0,1]],)"
                                   R"("rotation":[1,0,0,0]})"),
                        "missing \"translation\""));
  EXPECT_TRUE(rig_fails(three_cams(R"({"image_size":[704,256]})"), "camera 2: missing \"name\""));
}

TEST(RigFile, NonFiniteAndBadNumbers) {
  // JSON has no NaN: a file containing one is rejected by the parser, with its position.
  EXPECT_TRUE(rig_fails(rig_json(camera_json("CAM_FRONT", "[[NaN,0,352],[0,500,128],[0,0,1]]")), "invalid JSON"));
  EXPECT_TRUE(rig_fails(rig_json(camera_json("CAM_FRONT", "[[1e999,0,352],[0,500,128],[0,0,1]]")),
                        "number out of range at line 1"));
  EXPECT_TRUE(rig_fails(rig_json(camera_json("CAM_FRONT", "[[500,0,352],[0,500,128],[0,0,1]]",
                                             ",\"rotation\":[0,0,0,0]")),
                        "invalid JSON"));  // duplicate key
  std::string zero_q = R"({"name":"CAM_FRONT","image_size":[704,256],"K":[[500,0,352],[0,500,128],[0,0,1]],)"
                       R"("translation":[0,0,0],"rotation":[0,0,0,0]})";
  EXPECT_TRUE(rig_fails(rig_json(zero_q), "camera 0 (CAM_FRONT): rotation quaternion is zero"));
  std::string size0 = R"({"name":"CAM_FRONT","image_size":[0,256],"K":[[500,0,352],[0,500,128],[0,0,1]],)"
                      R"("translation":[0,0,0],"rotation":[1,0,0,0]})";
  EXPECT_TRUE(rig_fails(rig_json(size0), "must be positive"));
  std::string size_f = R"({"name":"CAM_FRONT","image_size":[704.5,256],"K":[[500,0,352],[0,500,128],[0,0,1]],)"
                       R"("translation":[0,0,0],"rotation":[1,0,0,0]})";
  EXPECT_TRUE(rig_fails(rig_json(size_f), "image_size must be [W, H] integers"));
  std::string size_neg = R"({"name":"CAM_FRONT","image_size":[-704,256],"K":[[500,0,352],[0,500,128],[0,0,1]],)"
                         R"("translation":[0,0,0],"rotation":[1,0,0,0]})";
  EXPECT_TRUE(rig_fails(rig_json(size_neg), "image_size must be [W, H] integers"));
}

TEST(RigFile, CameraCountAndNames) {
  std::string cams;
  for (int i = 0; i < 9; ++i) cams += (i ? "," : "") + camera_json("C" + std::to_string(i));
  EXPECT_TRUE(rig_fails(rig_json(cams), "9 cameras, at most 8"));
  EXPECT_TRUE(rig_fails(rig_json(""), "no cameras"));
  EXPECT_TRUE(rig_fails(rig_json(camera_json(std::string(32, 'X'))), "too long"));
  Rig rig;
  EXPECT_TRUE(parse_rig_json(rig_json(camera_json(std::string(31, 'X'))), &rig).ok());
  EXPECT_TRUE(rig_fails(rig_json(camera_json("")), "\"name\" is empty"));
  EXPECT_TRUE(rig_fails(rig_json(camera_json("A") + "," + camera_json("A")), "camera 1 (A): same name as camera 0"));
  EXPECT_TRUE(rig_fails(rig_json(camera_json("A\\u0000B")), "contains NUL"));
  EXPECT_TRUE(rig_fails(rig_json(camera_json("A", "[[500,0,352],[0,500,128],[0,0,1]]",
                                             ",\"source\":\"" + std::string(64, 's') + "\"")),
                        "source is too long"));
  EXPECT_TRUE(rig_fails("{\"name\":\"" + std::string(40, 'r') + "\",\"cameras\":[" + camera_json("A") + "]}",
                        "too long"));
}

TEST(RigFile, WrongFieldTypesAndUnknownFields) {
  EXPECT_TRUE(rig_fails("[]", "top level must be an object, got array"));
  EXPECT_TRUE(rig_fails("{\"cameras\":[]}", "missing \"name\""));
  EXPECT_TRUE(rig_fails("{\"name\":5,\"cameras\":[]}", "\"name\" must be a string, got number"));
  EXPECT_TRUE(rig_fails("{\"name\":\"r\"}", "missing \"cameras\""));
  EXPECT_TRUE(rig_fails("{\"name\":\"r\",\"cameras\":{}}", "\"cameras\" must be an array, got object"));
  EXPECT_TRUE(rig_fails("{\"name\":\"r\",\"cameras\":[3]}", "camera 0: must be an object, got number"));
  EXPECT_TRUE(rig_fails("{\"name\":\"r\",\"about\":1,\"cameras\":[" + camera_json("A") + "]}",
                        "\"about\" must be a string"));
  EXPECT_TRUE(rig_fails("{\"name\":\"r\",\"camera\":[]}", "unknown top-level field \"camera\""));
  EXPECT_TRUE(rig_fails(rig_json(R"({"name":7})"), "camera 0: \"name\" must be a string, got number"));
  EXPECT_TRUE(rig_fails(rig_json(camera_json("A", "[[500,0,352],[0,500,128],[0,0,1]]", ",\"source\":3")),
                        "camera 0 (A): \"source\" must be a string, got number"));
  EXPECT_TRUE(rig_fails(rig_json(camera_json("A", "[[500,0,352],[0,500,128],[0,0,1]]", ",\"rotaton\":[1,0,0,0]")),
                        "camera 0 (A): unknown field \"rotaton\""));
  EXPECT_TRUE(rig_fails(rig_json(R"({"name":"A","image_size":"704x256","K":[[500,0,352],[0,500,128],[0,0,1]],)"
                                 R"("translation":[0,0,0],"rotation":[1,0,0,0]})"),
                        "image_size must be [W, H] integers"));
  EXPECT_TRUE(rig_fails(rig_json(R"({"name":"A","image_size":[704,256],"K":[[500,0,352],[0,500,128],[0,0,1]],)"
                                 R"("translation":"here","rotation":[1,0,0,0]})"),
                        "translation must be 3 numbers"));
  EXPECT_TRUE(rig_fails(rig_json(R"({"name":"A","image_size":[704,256],"K":[[500,0,352],[0,500,128],[0,0,1]],)"
                                 R"("translation":[0,0,0],"rotation":[1,0,0]})"),
                        "rotation must be 4 numbers [w, x, y, z]"));
}

TEST(RigFile, LoadErrorsNameThePath) {
  Rig rig;
  Status st = load_rig_file("/nonexistent/rig.json", &rig);
  EXPECT_EQ(st.code, StatusCode::kIoError);
  EXPECT_NE(std::string(st.message).find("/nonexistent/rig.json"), std::string::npos) << st.message;
  const std::string path = ::testing::TempDir() + "dt_bad_rig.json";
  FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  std::fputs(three_cams(camera_json("CAM_BACK", "[[1,0,2],[0,1,2]]")).c_str(), f);
  std::fclose(f);
  st = load_rig_file(path, &rig);
  EXPECT_EQ(st.code, StatusCode::kBadRig);
  EXPECT_NE(std::string(st.message).find(path + ": camera 2 (CAM_BACK): K must be 3x3 numbers"), std::string::npos)
      << st.message;
  std::remove(path.c_str());
  EXPECT_EQ(parse_rig_json("{}", nullptr).code, StatusCode::kInvalidArgument);
}

TEST(ValidateRig, StructuralChecks) {
  Rig good;
  ASSERT_TRUE(load_rig_file(kRigPath, &good).ok());
  EXPECT_TRUE(validate_rig(good).ok());
  auto expect_bad = [](const Rig& r, const char* text) {
    Status st = validate_rig(r);
    EXPECT_EQ(st.code, StatusCode::kBadRig) << text;
    EXPECT_NE(std::string(st.message).find(text), std::string::npos) << st.message;
  };
  Rig r = good;
  r.n_cams = 0;
  expect_bad(r, "no cameras");
  r = good;
  r.n_cams = 9;
  expect_bad(r, "9 cameras, at most 8");
  r = good;
  r.cams[3].K[0] = std::numeric_limits<double>::quiet_NaN();
  expect_bad(r, "camera 3 (CAM_BACK): K has a non-finite number");
  r = good;
  r.cams[1].translation[2] = std::numeric_limits<double>::infinity();
  expect_bad(r, "camera 1 (CAM_FRONT_RIGHT): translation has a non-finite number");
  r = good;
  r.cams[0].rotation[1] = std::numeric_limits<double>::quiet_NaN();
  expect_bad(r, "rotation has a non-finite number");
  r = good;
  for (double& q : r.cams[5].rotation) q = 0.0;
  expect_bad(r, "camera 5 (CAM_BACK_RIGHT): rotation quaternion is zero");
  r = good;
  r.cams[0].height = 0;
  expect_bad(r, "must be positive");
  r = good;
  r.cams[0].K[8] = 2.0;
  expect_bad(r, "last row");
  r = good;
  r.cams[0].K[3] = 1.0;
  expect_bad(r, "upper triangular");
  r = good;
  std::memset(r.cams[2].name, 'A', sizeof r.cams[2].name);
  expect_bad(r, "camera 2: name is not NUL-terminated");
  r = good;
  std::memset(r.cams[2].source, 's', sizeof r.cams[2].source);
  expect_bad(r, "source is not NUL-terminated");
  r = good;
  std::memset(r.name, 'n', sizeof r.name);
  expect_bad(r, "rig name is not NUL-terminated");
  // Each term of the last row, each focal length, and a quaternion whose squared norm
  // overflows (finite components, 1e200² = inf).
  for (int i : {6, 7}) {
    r = good;
    r.cams[4].K[i] = 0.5;
    expect_bad(r, "camera 4 (CAM_BACK_LEFT): K must have last row [0, 0, 1]");
  }
  for (int i : {0, 4}) {
    r = good;
    r.cams[1].K[i] = -1.0;
    expect_bad(r, "camera 1 (CAM_FRONT_RIGHT): K: fx and fy must be positive");
  }
  r = good;
  r.cams[2].rotation[0] = 1e200;
  expect_bad(r, "camera 2 (CAM_FRONT_LEFT): rotation quaternion is too large");
}

}  // namespace
}  // namespace dtrt
