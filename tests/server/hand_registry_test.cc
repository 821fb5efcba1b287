// HandRegistry's cache of inline hands: keyed by the content hash of the description, bounded,
// least recently used out first, and never holding a description the loader rejected.

#include "hand_registry.h"

#include <gtest/gtest.h>

#include <string>

#include "grasp/validate.h"

namespace grasp::testing {
namespace {

namespace v1 = ::graspplan::v1;
using wire::HandRegistry;

// A one-finger hand: palm → two revolute joints → tip.
v1::HandSource Finger(const std::string& id, double upper = 1.5) {
  v1::HandSource source;
  v1::HandDescription* d = source.mutable_description();
  d->set_id(id);
  d->set_urdf(R"(<robot name="finger">
  <link name="palm"/><link name="proximal"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="palm"/><child link="proximal"/>
    <origin xyz="0 0 0.02"/><axis xyz="1 0 0"/><limit lower="-1" upper=")" +
              std::to_string(upper) + R"(" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="proximal"/><child link="tip"/>
    <origin xyz="0 0.05 0"/><axis xyz="1 0 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
</robot>)");
  d->set_palm_link("palm");
  v1::FingerDescription* f = d->add_fingers();
  f->set_name("f");
  f->set_tip_link("tip");
  f->mutable_tip_offset()->set_y(0.04);
  return source;
}

// What Resolve throws for a description the loader rejects ("" when it does not throw).
std::string Refusal(HandRegistry& registry, const v1::HandSource& source, HandModelPtr* model) {
  try {
    (void)registry.Resolve(source, model);
  } catch (const FieldError& e) {
    EXPECT_EQ(std::string(e.what()), e.field() + ": " + e.message());
    return e.what();
  }
  return "";
}

HandModelPtr Resolve(HandRegistry& registry, const v1::HandSource& source) {
  HandModelPtr model;
  const grpc::Status status = registry.Resolve(source, &model);
  EXPECT_TRUE(status.ok()) << status.error_message();
  return model;
}

TEST(InlineHandCache, TheSameDescriptionIsParsedOnce) {
  HandRegistry registry;
  const HandModelPtr first = Resolve(registry, Finger("a"));
  const HandModelPtr second = Resolve(registry, Finger("a"));
  ASSERT_NE(first, nullptr);
  EXPECT_EQ(first, second);  // the very same parsed model
  const HandRegistry::CacheStats stats = registry.InlineCacheStats();
  EXPECT_EQ(stats.size, 1u);
  EXPECT_EQ(stats.hits, 1u);
  EXPECT_EQ(stats.misses, 1u);
  // One number of the URDF changed: another hand.
  const HandModelPtr other = Resolve(registry, Finger("a", 1.4));
  EXPECT_NE(other, first);
  EXPECT_NEAR(other->joints()[0].upper, 1.4, 1e-12);
  EXPECT_EQ(registry.InlineCacheStats().size, 2u);
}

std::string Hex(const std::string& bytes) {
  static const char kDigits[] = "0123456789abcdef";
  std::string hex;
  for (const unsigned char b : bytes) hex += {kDigits[b >> 4], kDigits[b & 15]};
  return hex;
}

TEST(InlineHandCache, ContentHashIsSha256OfTheDescription) {
  // Known vectors: SHA-256 of the deterministic serialization, for the empty description (no
  // bytes: FIPS 180-2's empty-message digest) and for id "abc" (bytes 0a 03 61 62 63; digest from
  // Python's hashlib and `openssl dgst -sha256`).
  EXPECT_EQ(Hex(HandRegistry::ContentHash(v1::HandDescription())),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  v1::HandDescription abc;
  abc.set_id("abc");
  EXPECT_EQ(Hex(HandRegistry::ContentHash(abc)), "8ab7a6c5e74737878ac73863cb76739d15d4666de44e5756bf55a2f9e9ab5f44");
  const std::string a = HandRegistry::ContentHash(Finger("a").description());
  EXPECT_EQ(a.size(), 32u);
  v1::HandSource copy;
  ASSERT_TRUE(copy.ParseFromString(Finger("a").SerializeAsString()));
  EXPECT_EQ(HandRegistry::ContentHash(copy.description()), a);
  EXPECT_NE(HandRegistry::ContentHash(Finger("b").description()), a);
  EXPECT_NE(HandRegistry::ContentHash(Finger("a", 1.4).description()), a);
}

TEST(InlineHandCache, IsBoundedLeastRecentlyUsedOut) {
  HandRegistry registry(2);
  const HandModelPtr a = Resolve(registry, Finger("a"));
  Resolve(registry, Finger("b"));
  Resolve(registry, Finger("a"));  // a is now the most recently used
  Resolve(registry, Finger("c"));  // evicts b
  EXPECT_EQ(registry.InlineCacheStats().size, 2u);
  EXPECT_EQ(Resolve(registry, Finger("a")), a);  // still cached
  const std::size_t misses = registry.InlineCacheStats().misses;
  Resolve(registry, Finger("b"));  // parsed again
  EXPECT_EQ(registry.InlineCacheStats().misses, misses + 1);
  EXPECT_EQ(registry.InlineCacheStats().size, 2u);
}

TEST(InlineHandCache, SizeZeroKeepsNothing) {
  HandRegistry registry(0);
  const HandModelPtr first = Resolve(registry, Finger("a"));
  const HandModelPtr second = Resolve(registry, Finger("a"));
  EXPECT_NE(first, second);
  EXPECT_EQ(registry.InlineCacheStats().size, 0u);
}

TEST(InlineHandCache, RejectedDescriptionsAreNotKept) {
  HandRegistry registry;
  v1::HandSource bad = Finger("bad");
  bad.mutable_description()->mutable_fingers(0)->set_tip_link("nowhere");
  HandModelPtr model;
  const std::string refusal = Refusal(registry, bad, &model);
  EXPECT_EQ(refusal.rfind("hand.description.", 0), 0u) << refusal;
  EXPECT_EQ(model, nullptr);
  EXPECT_EQ(registry.InlineCacheStats().size, 0u);
}

// A loader error names its field: the URDF's own content (a joint's limits) is hand.description.urdf,
// a description field is itself.
TEST(InlineHands, LoaderErrorsNameTheirField) {
  HandRegistry registry;
  HandModelPtr model;
  std::string refusal = Refusal(registry, Finger("limits", -2.0), &model);  // j1: lower -1 above upper -2
  EXPECT_EQ(refusal.rfind("hand.description.urdf: joint 'j1': ", 0), 0u) << refusal;
  v1::HandSource tip = Finger("tip");
  tip.mutable_description()->mutable_fingers(0)->set_tip_link("nowhere");
  refusal = Refusal(registry, tip, &model);
  EXPECT_EQ(refusal.rfind("hand.description.fingers[0]", 0), 0u) << refusal;
  v1::HandSource limit = Finger("override");
  v1::JointLimit* l = limit.mutable_description()->add_joint_limits();
  l->set_joint("no_such_joint");
  l->set_lower(0.0);
  l->set_upper(1.0);
  refusal = Refusal(registry, limit, &model);
  EXPECT_EQ(refusal.rfind("hand.description.joint_limits[0].joint: ", 0), 0u) << refusal;
  v1::HandSource xml = Finger("xml");
  xml.mutable_description()->set_urdf("<robot name='x'><link name='palm'>");
  refusal = Refusal(registry, xml, &model);
  EXPECT_EQ(refusal.rfind("hand.description.urdf: malformed", 0), 0u) << refusal;
}

}  // namespace
}  // namespace grasp::testing
