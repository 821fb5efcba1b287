// LoadHand on hostile URDF text: every input gives a model or std::invalid_argument, quickly.

#include <gtest/gtest.h>

#include <random>
#include <string>

#include "grasp/urdf_loader.h"
#include "test_util.h"

namespace grasp {
namespace {

// A palm with one finger of two revolute joints; {JOINT1} and {JOINTS} are placeholders.
constexpr const char* kHand = R"(<?xml version="1.0" encoding="UTF-8"?>
<!-- a comment may say <anything> & 100% -->
<robot name="hostile">
  <link name="palm"><visual><geometry><mesh filename="package://nowhere/palm.stl"/></geometry></visual></link>
  <link name="l1"/><link name="l2"/>
  <joint name="j1" type="revolute"><parent link="palm"/><child link="l1"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.04 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/>
    <mimic joint="j1" multiplier="1" offset="0"/></joint>
</robot>
)";

HandDescription Hand(const std::string& urdf = kHand) {
  HandDescription d;
  d.id = "hostile";
  d.urdf = urdf;
  d.palm_link = "palm";
  d.fingers = {{"f", "l2", Eigen::Vector3d(0.02, 0, 0)}};
  return d;
}

// kHand with the first `from` replaced by `to`.
std::string Edited(const std::string& from, const std::string& to) {
  std::string s = kHand;
  const size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return at == std::string::npos ? s : s.replace(at, from.size(), to);
}

void ExpectRejected(const std::string& urdf, const std::string& fragment) {
  try {
    (void)LoadHand(Hand(urdf));
    ADD_FAILURE() << "expected std::invalid_argument containing '" << fragment << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

std::string Repeat(const std::string& s, size_t n) {
  std::string out;
  out.reserve(s.size() * n);
  for (size_t i = 0; i < n; ++i) out += s;
  return out;
}

TEST(UrdfHostile, ValidHandStillLoads) {
  EXPECT_EQ(LoadHand(Hand())->num_joints(), 2);
  // A byte order mark, single quotes, a CDATA section and a processing instruction are fine.
  std::string urdf =
      "\xEF\xBB\xBF" + Edited("<link name=\"l1\"/>", "<link name='l1'><![CDATA[ x ]]><?pi x?></link>");
  EXPECT_EQ(LoadHand(Hand(urdf))->num_joints(), 2);
  // The caps leave room: the largest real hand is a thirtieth of the size cap.
  EXPECT_LT(testing::ReadFile(testing::SharedPath("hands/shadow_hand/shadow_hand_right.urdf")).size(),
            kMaxUrdfBytes / 30);
}

// <collision> elements: more than kMaxCollisionBodies usable ones are refused; huge, tiny or
// unusable ones are warnings (the link capsule stands in), never a failure to load.
TEST(UrdfHostile, CollisionBodiesAreBoundedAndNeverFatal) {
  const std::string box = "<collision><geometry><box size=\"0.01 0.01 0.01\"/></geometry></collision>";
  ExpectRejected(
      Edited("<link name=\"l1\"/>", "<link name=\"l1\">" + Repeat(box, kMaxCollisionBodies + 1) + "</link>"),
      "expected at most 1024 collision bodies, got 1025");
  EXPECT_EQ(LoadHand(Hand(Edited("<link name=\"l1\"/>",
                                 "<link name=\"l1\">" + Repeat(box, kMaxCollisionBodies) + "</link>")))
                ->bodies()
                .size(),
            static_cast<size_t>(kMaxCollisionBodies));
  const std::string odd =
      "<collision><geometry><box size=\"5 0.01 0.01\"/></geometry></collision>"
      "<collision><geometry><sphere radius=\"0\"/></geometry></collision>"
      "<collision><geometry><cylinder radius=\"0.01\" length=\"0\"/></geometry></collision>";
  const HandModelPtr model =
      LoadHand(Hand(Edited("<link name=\"l2\"/>", "<link name=\"l2\">" + odd + "</link>")));
  EXPECT_EQ(model->warnings().size(), 3u);
  ASSERT_EQ(model->bodies().size(), 1u);
  EXPECT_TRUE(model->bodies()[0].stand_in);
  EXPECT_NEAR(model->bodies()[0].length, 0.02, 1e-12);  // from j2's origin to the fingertip
}

TEST(UrdfHostile, RejectsDoctypeAndEntities) {
  // Billion laughs: ten levels of ten references each.
  std::string laughs = "<?xml version=\"1.0\"?>\n<!DOCTYPE robot [\n<!ENTITY l0 \"ha\">\n";
  for (int i = 1; i <= 10; ++i) {
    laughs +=
        "<!ENTITY l" + std::to_string(i) + " \"" + Repeat("&l" + std::to_string(i - 1) + ";", 10) + "\">\n";
  }
  laughs += "]>\n<robot name=\"&l10;\"><link name=\"palm\"/></robot>\n";
  // The message says where it stopped: at the declaration (byte 22), before any entity exists to
  // expand (no clock needed to tell an expansion from a refusal).
  ExpectRejected(laughs,
                 "urdf: rejected: a DOCTYPE declaration at byte 22; DTDs and entities are not accepted");
  // An external entity / external DTD.
  ExpectRejected("<!DOCTYPE robot SYSTEM \"file:///etc/passwd\">" + std::string(kHand).substr(39),
                 "urdf: rejected: a DOCTYPE declaration");
  ExpectRejected(
      Edited("<link name=\"l1\"/>", "<link name=\"l1\"><!ENTITY x SYSTEM \"http://example.com/\"></link>"),
      "urdf: rejected: an ENTITY declaration");
  ExpectRejected(Edited("<robot", "<!ELEMENT robot ANY><robot"), "urdf: rejected: a <! declaration");
}

TEST(UrdfHostile, RejectsDeepNestingQuickly) {
  const size_t levels = 100000;
  const std::string urdf = "<robot name=\"deep\"><link name=\"palm\">" + Repeat("<a>", levels) +
                           Repeat("</a>", levels) + "</link></robot>";
  // Refused at the 33rd level, as the message says, not after building 100,000.
  ExpectRejected(urdf, "urdf: too deep: elements nested more than 32 levels");
  // Deep but within the cap: the parser gets it.
  const std::string ok =
      Edited("<link name=\"l1\"/>", "<link name=\"l1\">" + Repeat("<a>", kMaxUrdfDepth - 2) +
                                        Repeat("</a>", kMaxUrdfDepth - 2) + "</link>");
  EXPECT_EQ(LoadHand(Hand(ok))->num_joints(), 2);
}

TEST(UrdfHostile, RejectsOversizeText) {
  std::string urdf = kHand;
  urdf += Repeat(" ", kMaxUrdfBytes + 1 - urdf.size());
  ExpectRejected(urdf, "urdf: too large: 1048577 bytes, the limit is 1048576");
  urdf.pop_back();
  EXPECT_EQ(LoadHand(Hand(urdf))->num_joints(), 2);  // exactly at the cap
}

TEST(UrdfHostile, RejectsTooManyLinksJointsOrAttributes) {
  std::string links;
  for (int i = 0; i < kMaxUrdfLinks; ++i) links += "<link name=\"x" + std::to_string(i) + "\"/>";
  ExpectRejected(Edited("<link name=\"l1\"/>", "<link name=\"l1\"/>" + links),
                 "urdf: too many links: more than 256");
  std::string joints;
  for (int i = 0; i < kMaxUrdfJoints; ++i) {
    joints += "<joint name=\"y" + std::to_string(i) +
              "\" type=\"fixed\"><parent link=\"palm\"/><child link=\"z" + std::to_string(i) + "\"/></joint>";
  }
  ExpectRejected(Edited("</robot>", joints + "</robot>"), "urdf: too many joints: more than 256");
  std::string attributes;
  for (int i = 0; i < kMaxUrdfAttributes; ++i) attributes += " a" + std::to_string(i) + "=\"\"";
  ExpectRejected(Edited("<link name=\"l1\"", "<link name=\"l1\"" + attributes),
                 "urdf: too many attributes: more than 32 on element <link>");
}

TEST(UrdfHostile, RejectsBadBytes) {
  ExpectRejected(Edited("hostile\"", std::string("host\0ile\"", 9)), "urdf: malformed: a NUL byte (at byte");
  ExpectRejected(Edited("hostile\"", "host\xC3ile\""), "urdf: malformed: not valid UTF-8");
  ExpectRejected(Edited("hostile\"", "hostile\xE2\x82\""), "urdf: malformed: not valid UTF-8");
  ExpectRejected(Edited("hostile\"", "hostile\xF0"), "urdf: malformed: not valid UTF-8");
  // urdfdom 3.0.1 passes some values to printf as the format: "%n" would abort the process.
  ExpectRejected(Edited("0.04 0 0", "%s%n 0 0"), "urdf: rejected: '%' at byte");
  ExpectRejected(Edited("<link name=\"l2\"/>", "<link name=\"l2\">100%</link>"),
                 "urdf: rejected: '%' at byte");
}

TEST(UrdfHostile, RejectsMalformedXml) {
  ExpectRejected(Edited("</robot>", ""), "urdf: malformed: element <robot> is not closed");
  ExpectRejected(Edited("</joint>\n</robot>", "</robot>"), "urdf: malformed: expected </joint>, got </robot");
  ExpectRejected(Edited("type=\"revolute\"", "type=revolute"),
                 "urdf: malformed: expected a quoted value for attribute 'type'");
  ExpectRejected(Edited("type=\"revolute\"", "type=\"revolute\" type=\"fixed\""),
                 "attribute 'type' given twice");
  ExpectRejected(std::string(kHand) + "<robot name=\"two\"/>", "urdf: malformed: a second root element");
  ExpectRejected("just text", "urdf: malformed: text outside the root element");
  ExpectRejected(Edited("<?xml version=\"1.0\"", "<?xml version=\"1.0>\""),
                 "urdf: malformed: expected a plain value");
  ExpectRejected(Edited("<link name=\"l2\"/>", "<link name=\"l2\"/><1/>"),
                 "'<' not followed by an element name");
  ExpectRejected("<robot name=\"r\"><!-- <link name=\"palm\"/>", "urdf: malformed: a comment is not closed");
}

TEST(UrdfHostile, RejectsJointsThatAreNotATree) {
  // A link that is the child of two joints (urdfdom would keep the last).
  ExpectRejected(
      Edited("</robot>",
             "<joint name=\"j3\" type=\"fixed\"><parent link=\"palm\"/><child link=\"l2\"/></joint></robot>"),
      "urdf: malformed: link 'l2' is the child of two joints, 'j2' and 'j3'");
  // A loop away from the root (urdfdom accepts it).
  ExpectRejected(
      Edited("</robot>",
             "<link name=\"a\"/><link name=\"b\"/>"
             "<joint name=\"ab\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>"
             "<joint name=\"ba\" type=\"fixed\"><parent link=\"b\"/><child link=\"a\"/></joint></robot>"),
      "urdf: malformed: link 'a' is its own ancestor (joint 'ba' closes a loop)");
  // A loop through the palm: no root left.
  ExpectRejected(
      Edited(
          "</robot>",
          "<joint name=\"back\" type=\"fixed\"><parent link=\"l2\"/><child link=\"palm\"/></joint></robot>"),
      "urdf: malformed: link 'palm' is its own ancestor (joint 'back' closes a loop)");
  // A link that is its own parent.
  ExpectRejected(Edited("<child link=\"l2\"/>", "<child link=\"l1\"/>"),
                 "urdf: malformed: joint 'j2': link 'l1' is its own parent");
  ExpectRejected(
      Edited("<parent link=\"palm\"/><child link=\"l1\"/>", "<parent link=\"l1\"/><child link=\"l1\"/>"),
      "urdf: malformed: joint 'j1': link 'l1' is its own parent");
}

TEST(UrdfHostile, RejectsMissingLinks) {
  ExpectRejected(Edited("<parent link=\"l1\"/>", "<parent link=\"nowhere\"/>"),
                 "urdf: malformed: joint 'j2': parent link 'nowhere' is not a link of the robot");
  ExpectRejected(Edited("<child link=\"l2\"/>", "<child link=\"nowhere\"/>"),
                 "urdf: malformed: joint 'j2': child link 'nowhere' is not a link of the robot");
  ExpectRejected(Edited("<parent link=\"l1\"/>", ""),
                 "urdf: malformed: joint 'j2': expected <parent link=\"...\"/>, got none");
  ExpectRejected(Edited("<child link=\"l2\"/>", "<child/>"),
                 "urdf: malformed: joint 'j2': expected <child link=\"...\"/>, got none");
  ExpectRejected(Edited("<link name=\"l2\"/>", "<link name=\"l2\"/><link name=\"l2\"/>"),
                 "urdf: malformed: two links named 'l2'");
  ExpectRejected(Edited("name=\"j2\"", "name=\"j1\""), "urdf: malformed: two joints named 'j1'");
}

TEST(UrdfHostile, RejectsNonFiniteAndBadNumbers) {
  // urdfdom rejects what is not one finite double; its message names the value and the joint.
  for (const char* bad : {"nan", "inf", "-inf", "1e999", "1.0abc"}) {
    SCOPED_TRACE(bad);
    const std::string b = bad;
    ExpectRejected(Edited("xyz=\"0.04 0 0\"", "xyz=\"" + b + " 0 0\""), "[" + b + "]");
    ExpectRejected(Edited("xyz=\"0.04 0 0\"", "xyz=\"" + b + " 0 0\""), "origin element for joint [j2]");
    ExpectRejected(Edited("rpy=\"0 0 0\"", "rpy=\"0 " + b + " 0\""), "origin element for joint [j1]");
    ExpectRejected(Edited("<axis xyz=\"0 1 0\"/>", "<axis xyz=\"0 1 " + b + "\"/>"),
                   "axis element for joint [j2]");
    ExpectRejected(Edited("lower=\"0\"", "lower=\"" + b + "\""),
                   "lower value (" + b + ") is not a valid float");
    ExpectRejected(Edited("upper=\"1.5\"", "upper=\"" + b + "\""),
                   "upper value (" + b + ") is not a valid float");
    ExpectRejected(Edited("upper=\"1.5\"", "upper=\"" + b + "\""), "limit element for joint [j2]");
    ExpectRejected(Edited("effort=\"1\"", "effort=\"" + b + "\""),
                   "effort value (" + b + ") is not a valid float");
    ExpectRejected(Edited("multiplier=\"1\"", "multiplier=\"" + b + "\""), "multiplier value (" + b + ")");
    ExpectRejected(Edited("offset=\"0\"", "offset=\"" + b + "\""), "mimic element for joint  [j2]");
  }
  ExpectRejected(Edited("<axis xyz=\"0 1 0\"/>", "<axis xyz=\"0 0 0\"/>"),
                 "joint 'j2': <axis xyz> has zero length");
  ExpectRejected(Edited("lower=\"0\" upper=\"1.5\"", "lower=\"2\" upper=\"1.5\""),
                 "joint 'j2': expected <limit lower> below upper, got lower=2 upper=1.5");
}

// Random edits of a valid URDF: a model or std::invalid_argument, nothing else (the fuzz target
// does this at length).
TEST(UrdfHostile, RandomEditsGiveAModelOrInvalidArgument) {
  std::mt19937 rng(20240611);
  const std::string alphabet =
      "<>/=\"'&;#x!?-[]% \n\x80\xC3\xA9\xEF\xBB\xBF\0"
      "0123456789.eE+-nanif";
  int loaded = 0;
  for (int n = 0; n < 3000; ++n) {
    std::string urdf = kHand;
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t at = rng() % urdf.size();
      switch (rng() % 3) {
        case 0:
          urdf[at] = alphabet[rng() % alphabet.size()];
          break;
        case 1:
          urdf.erase(at, 1 + rng() % 8);
          break;
        default:
          urdf.insert(at, 1, alphabet[rng() % alphabet.size()]);
          break;
      }
    }
    try {
      loaded += LoadHand(Hand(urdf)) != nullptr;
    } catch (const std::invalid_argument&) {
    }
  }
  EXPECT_GT(loaded, 0);
}

}  // namespace
}  // namespace grasp
