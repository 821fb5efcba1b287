// Integration tests: a real graspd process on a loopback port, the C++ client and graspctl.

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cstdint>
#include <cmath>
#include <limits>
#include <filesystem>
#include <map>
#include <set>
#include <mutex>
#include <random>
#include <sstream>
#include <thread>

#include "grasp/builtin_hands.h"
#include "grasp/kinematics.h"
#include "grasp/planner.h"
#include "conversions.h"
#include "grasp_client.h"
#include "graspplan/tools/v1/tool_output.pb.h"
#include "process.h"
#include "sanitized.h"
#include "test_util.h"
#include "urdf_reference.h"

namespace grasp::testing {
namespace {

namespace v1 = ::graspplan::v1;
using ::grpc::StatusCode;
using ServingStatus = ::grpc::health::v1::HealthCheckResponse::ServingStatus;


template <typename Message>
Message ParseJson(const std::string& text) {
  Message m;
  const auto status = google::protobuf::util::JsonStringToMessage(text, &m);
  EXPECT_TRUE(status.ok()) << status.message() << "\n" << text;
  return m;
}


// Everything of an answer but its timing.
v1::PlanGraspResponse WithoutTiming(v1::PlanGraspResponse r) {
  r.mutable_stats()->clear_solve_time();
  r.mutable_stats()->clear_queue_time();
  return r;
}

void ExpectHealthy(client::GraspClient& client) {
  ServingStatus serving{};
  const grpc::Status s = client.Health(&serving);
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(serving, ::grpc::health::v1::HealthCheckResponse::SERVING);
}

// The answer checked against a reference that shares no code with graspd (urdf_reference.h: the
// hand as a URDF written by the test, urdfdom and KDL): every joint reported once and within its
// limits, every fingertip by KDL's forward kinematics within 1e-6 m of its contact, and the
// answer's DXT equal to the one recomputed from the joints and the limits.
void ExpectOnContacts(const v1::PlanGraspRequest& request, const v1::PlanGraspResponse& response,
                      const testing::UrdfReference& hand = testing::Bh3Reference()) {
  ASSERT_EQ(response.joints_size(), static_cast<int>(hand.joints().size()));
  std::map<std::string, double> q;
  for (const v1::JointState& j : response.joints()) {
    ASSERT_TRUE(q.emplace(j.name(), j.position()).second) << "twice: " << j.name();
    ASSERT_NE(std::find(hand.joints().begin(), hand.joints().end(), j.name()), hand.joints().end()) << j.name();
    EXPECT_GE(j.position(), hand.Limits(j.name()).first) << j.name();
    EXPECT_LE(j.position(), hand.Limits(j.name()).second) << j.name();
  }
  const auto& p = response.palm_pose().position();
  const auto& o = response.palm_pose().orientation();
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  X_WL.linear() = Eigen::Quaterniond(o.w(), o.x(), o.y(), o.z()).normalized().toRotationMatrix();
  X_WL.translation() << p.x(), p.y(), p.z();
  for (const v1::Contact& c : request.contacts()) {
    const int f = hand.FindFinger(c.finger());
    ASSERT_GE(f, 0) << c.finger();
    EXPECT_LE((hand.Fingertip(X_WL, f, q) - Eigen::Vector3d(c.position().x(), c.position().y(), c.position().z())).norm(),
              1e-6)
        << c.finger();
  }
  EXPECT_NEAR(response.dexterity(), hand.Dexterity(q), 1e-9) << "DXT from the joints and the limits";
}

v1::EvaluateDexterityRequest EvaluateAnswer(const v1::PlanGraspResponse& answer) {
  v1::EvaluateDexterityRequest e;
  e.mutable_hand()->set_hand_id("bh3");
  for (const v1::JointState& j : answer.joints()) {
    v1::JointState* s = e.add_joints();
    s->set_name(j.name());
    s->set_position(j.position());
  }
  return e;
}

// One server for the tests that do not stop it; a hands directory with the D'Claw URDF.
class Service : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    hands_dir_ = new std::string(MakeTempDir());
    WriteFile(*hands_dir_ + "/dclaw.hand.json", R"({
      "id": "dclaw",
      "urdf_file": ")" + std::string(GRASP_SHARED_DIR) +
                                                    R"(/hands/dclaw_gripper/dclaw_gripper.urdf",
      "palm_link": "base_link",
      "fingers": [{"name": "f1", "tip_link": "link_f1_head"}, {"name": "f2", "tip_link": "link_f2_head"},
                  {"name": "f3", "tip_link": "link_f3_head"}]
    })");
    server_ = new GraspdProcess({"--hands-dir", *hands_dir_, "--max-concurrent-solves", "16"});
  }
  static void TearDownTestSuite() {
    delete server_;
    delete hands_dir_;
  }
  void SetUp() override {
    ASSERT_TRUE(server_->serving()) << server_->log();
    client_ = std::make_unique<client::GraspClient>(server_->address());
  }

  static GraspdProcess* server_;
  static std::string* hands_dir_;
  std::unique_ptr<client::GraspClient> client_;
};
GraspdProcess* Service::server_ = nullptr;
std::string* Service::hands_dir_ = nullptr;

TEST_F(Service, PaperScenarioThroughTheCppClient) {
  const v1::PlanGraspRequest request = PaperRequest();
  v1::PlanGraspResponse response;
  const grpc::Status s = client_->PlanGrasp(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(response.status(), v1::PLAN_STATUS_OPTIMAL) << response.message();
  ExpectOnContacts(request, response);
  EXPECT_GT(response.dexterity(), response.initial_dexterity() + 0.5);
  EXPECT_NEAR(response.initial_palm_pose().position().x(), 0.0475, 1e-12);
  EXPECT_EQ(response.fingers_size(), 3);
  for (const v1::FingerResult& f : response.fingers()) EXPECT_TRUE(f.reached()) << f.name();
  EXPECT_FALSE(response.limiting_joint().empty());

  // EvaluateDexterity of the answer gives back the same DXT.
  v1::EvaluateDexterityResponse evaluated;
  const grpc::Status e = client_->EvaluateDexterity(EvaluateAnswer(response), &evaluated);
  ASSERT_TRUE(e.ok()) << e.error_message();
  EXPECT_EQ(evaluated.dexterity(), response.dexterity());
  EXPECT_TRUE(evaluated.within_limits());
  EXPECT_EQ(evaluated.limiting_joint(), response.limiting_joint());
  ASSERT_EQ(evaluated.fingers_size(), 3);
  // Each finger's manipulability (Yoshikawa: sqrt(det(J Jᵀ)), J = ∂p/∂θ of its three joints)
  // recomputed from the reference's fingertip by central differences, and one finger that is not
  // singular there (the thumb's ~1e-4 m³; a measure stuck at 0 would pass the others).
  std::map<std::string, double> q;
  for (const v1::JointState& j : response.joints()) q[j.name()] = j.position();
  for (const v1::FingerResult& m : evaluated.fingers()) {
    const testing::UrdfReference& ref = testing::Bh3Reference();
    const int f = ref.FindFinger(m.name());
    ASSERT_GE(f, 0) << m.name();
    Eigen::Matrix3d J;
    const char* joints[] = {"_lateral", "_flex1", "_flex2"};
    for (int c = 0; c < 3; ++c) {
      std::map<std::string, double> plus = q, minus = q;
      plus[m.name() + joints[c]] += 1e-6;
      minus[m.name() + joints[c]] -= 1e-6;
      J.col(c) = (ref.Fingertip(Eigen::Isometry3d::Identity(), f, plus) -
                  ref.Fingertip(Eigen::Isometry3d::Identity(), f, minus)) / 2e-6;
    }
    // (A straight finger, as DXT's mid-range makes bh3's, is singular: det ≈ 0, rounding either way.)
    const double yoshikawa = std::sqrt(std::max(0.0, (J * J.transpose()).determinant()));
    EXPECT_NEAR(m.manipulability(), yoshikawa, 1e-6 * yoshikawa + 1e-9) << m.name();
    if (m.name() == "thumb") {
      EXPECT_GT(yoshikawa, 1e-6);
    }
  }

  // And at the answer's palm pose, finger IK finds every contact.
  v1::EvaluateDexterityRequest by_pose;
  by_pose.mutable_hand()->set_hand_id("bh3");
  *by_pose.mutable_palm_pose() = response.palm_pose();
  *by_pose.mutable_contacts() = request.contacts();
  v1::EvaluateDexterityResponse at_pose;
  ASSERT_TRUE(client_->EvaluateDexterity(by_pose, &at_pose).ok());
  for (const v1::FingerResult& f : at_pose.fingers()) {
    EXPECT_TRUE(f.reached()) << f.name();
    EXPECT_LE(f.residual(), 1e-6);
  }
}

TEST_F(Service, ListHandsAndHealth) {
  ExpectHealthy(*client_);
  ServingStatus serving{};
  ASSERT_TRUE(client_->Health(&serving, "graspplan.v1.GraspPlannerService").ok());
  EXPECT_EQ(serving, ::grpc::health::v1::HealthCheckResponse::SERVING);
  v1::ListHandsResponse hands;
  ASSERT_TRUE(client_->ListHands(&hands).ok());
  ASSERT_EQ(hands.hands_size(), 3);
  EXPECT_EQ(hands.hands(0).id(), "bh3");
  EXPECT_EQ(hands.hands(0).source(), "built-in");
  EXPECT_EQ(hands.hands(0).fingers_size(), 3);
  EXPECT_EQ(hands.hands(0).joints_size(), 9);
  EXPECT_EQ(hands.hands(0).fingers(1).name(), "index");
  EXPECT_EQ(hands.hands(0).fingers(1).joints(2), "index_flex2");
  EXPECT_EQ(hands.hands(1).id(), "bh3-paper");
  EXPECT_EQ(hands.hands(1).source(), "built-in");
  EXPECT_EQ(hands.hands(1).joints_size(), 9);
  EXPECT_EQ(hands.hands(2).id(), "dclaw");
  EXPECT_EQ(hands.hands(2).joints_size(), 9);
  EXPECT_NE(hands.hands(2).source().find("dclaw.hand.json"), std::string::npos);
  // Collision bodies: none for the built-in hands (no URDF); the D'Claw's 27 <collision> boxes and,
  // for each finger link whose collision is a mesh (not read), its link capsule, each warned of
  // in ListHands and in graspd's log.
  EXPECT_EQ(hands.hands(0).bodies_size(), 0);
  EXPECT_EQ(hands.hands(0).warnings_size(), 0);
  const v1::HandInfo& dclaw = hands.hands(2);
  int boxes = 0, stand_ins = 0;
  for (const v1::CollisionBodyInfo& b : dclaw.bodies()) {
    EXPECT_FALSE(b.link().empty());
    if (b.shape() == v1::BODY_SHAPE_BOX) {
      ++boxes;
      EXPECT_GT(b.size().x() * b.size().y() * b.size().z(), 0.0) << b.link();
    }
    if (b.stand_in()) {
      ++stand_ins;
      EXPECT_EQ(b.shape(), v1::BODY_SHAPE_CAPSULE);
      EXPECT_FALSE(b.joint().empty()) << "a stand-in is a finger link's";
    }
  }
  EXPECT_EQ(boxes, 27);
  EXPECT_EQ(stand_ins, 3);
  ASSERT_EQ(dclaw.warnings_size(), 4);
  for (const std::string& w : dclaw.warnings()) {
    EXPECT_NE(w.find("mesh"), std::string::npos) << w;
    EXPECT_NE(server_->log().find(w.substr(0, 30)), std::string::npos) << "graspd's log lacks: " << w;
  }
  EXPECT_NE(server_->log().find("hand_warning"), std::string::npos);
}

TEST_F(Service, RequestIdIsEchoed) {
  client::CallOptions options;
  std::string echoed;
  options.request_id = "test-1234";
  options.response_request_id = &echoed;
  v1::ListHandsResponse hands;
  ASSERT_TRUE(client_->ListHands(&hands, options).ok());
  EXPECT_EQ(echoed, "test-1234");
  options.request_id.clear();
  ASSERT_TRUE(client_->ListHands(&hands, options).ok());
  EXPECT_EQ(echoed.size(), 16u);  // generated
  EXPECT_NE(server_->log().find("request_id=test-1234"), std::string::npos);
}

// The D'Claw described inline, its three fingers on contacts at their mid-range fingertips.
v1::PlanGraspRequest DclawThreeFingers() {
  v1::PlanGraspRequest request;
  v1::HandDescription* d = request.mutable_hand()->mutable_description();
  d->set_id("dclaw-inline");
  d->set_urdf(ReadFile(SharedPath("hands/dclaw_gripper/dclaw_gripper.urdf")));
  d->set_palm_link("base_link");
  for (int i = 1; i <= 3; ++i) {
    v1::FingerDescription* f = d->add_fingers();
    f->set_name("f" + std::to_string(i));
    f->set_tip_link("link_f" + std::to_string(i) + "_head");
  }
  // Contacts at the mid-range fingertips (FK_TIPS.md) with the palm at the origin: DXT 1 is possible.
  const double tips[3][3] = {{0.2160, 0.1045, 0.0109}, {0.2158, -0.0447, -0.0956}, {0.2170, -0.0595, 0.0872}};
  for (int i = 0; i < 3; ++i) {
    v1::Contact* c = request.add_contacts();
    c->set_finger("f" + std::to_string(i + 1));
    c->mutable_position()->set_x(tips[i][0]);
    c->mutable_position()->set_y(tips[i][1]);
    c->mutable_position()->set_z(tips[i][2]);
  }
  request.mutable_human()->mutable_palm_pose()->mutable_position()->set_x(0.01);
  request.mutable_options()->set_scale(1.0);
  return request;
}

TEST_F(Service, InlineHandDescription) {
  const v1::PlanGraspRequest request = DclawThreeFingers();
  v1::PlanGraspResponse response;
  const grpc::Status s = client_->PlanGrasp(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(response.status(), v1::PLAN_STATUS_OPTIMAL) << response.message();
  EXPECT_GT(response.dexterity(), 0.99);
}

// HandDescription.palm_frame over the wire: the paper's palm frame F at X_LF in palm_link. The
// master-slave mapping places F (not the link) at the human palm, so with X_LF the start palm pose
// is the one without it times X_LF⁻¹, and, the orientation fixed, so is the answer's orientation;
// options.approach.palm_axis is read in F: a cone about F's z at the answer is met, one as tight
// about the link's z (0.4 rad away) is refused as one no fixed orientation can meet. By this test's own arithmetic on the poses.
TEST_F(Service, PalmFrameOverTheWire) {
  const auto pose = [](const v1::Pose& p) {
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    const auto& q = p.orientation();
    X.linear() = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
    X.translation() = Eigen::Vector3d(p.position().x(), p.position().y(), p.position().z());
    return X;
  };
  Eigen::Isometry3d X_LF = Eigen::Isometry3d::Identity();
  X_LF.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX()).toRotationMatrix();
  X_LF.translation() = Eigen::Vector3d(0.004, -0.003, 0.006);
  const v1::PlanGraspRequest plain = DclawThreeFingers();
  v1::PlanGraspRequest framed = plain;
  v1::Pose* f = framed.mutable_hand()->mutable_description()->mutable_palm_frame();
  const Eigen::Quaterniond q_LF(X_LF.linear());
  f->mutable_position()->set_x(X_LF.translation().x());
  f->mutable_position()->set_y(X_LF.translation().y());
  f->mutable_position()->set_z(X_LF.translation().z());
  f->mutable_orientation()->set_w(q_LF.w());
  f->mutable_orientation()->set_x(q_LF.x());
  f->mutable_orientation()->set_y(q_LF.y());
  f->mutable_orientation()->set_z(q_LF.z());
  v1::PlanGraspResponse a, b;
  ASSERT_TRUE(client_->PlanGrasp(plain, &a).ok());
  ASSERT_TRUE(client_->PlanGrasp(framed, &b).ok());
  const Eigen::Isometry3d start_a = pose(a.initial_palm_pose()), start_b = pose(b.initial_palm_pose());
  EXPECT_LE((start_b.matrix() - (start_a * X_LF.inverse()).matrix()).norm(), 1e-9)
      << "start without palm_frame:\n" << start_a.matrix() << "\nwith:\n" << start_b.matrix();
  ASSERT_EQ(b.status(), v1::PLAN_STATUS_OPTIMAL) << b.message();
  const testing::UrdfReference dclaw(framed.hand().description().urdf(), "base_link",
                                     {{"f1", "link_f1_head"}, {"f2", "link_f2_head"}, {"f3", "link_f3_head"}});
  ExpectOnContacts(framed, b, dclaw);
  const Eigen::Matrix3d R_WL = pose(b.palm_pose()).linear();
  EXPECT_LE((R_WL - start_b.linear()).norm(), 1e-9);  // the orientation fixed: the start's
  EXPECT_GT((R_WL - pose(a.palm_pose()).linear()).norm(), 0.1);

  v1::PlanGraspResponse cone_answer;
  const auto with_cone = [&](const Eigen::Vector3d& direction) {
    v1::PlanGraspRequest r = framed;
    v1::ApproachCone* cone = r.mutable_options()->mutable_approach();
    cone->mutable_direction()->set_x(direction.x());
    cone->mutable_direction()->set_y(direction.y());
    cone->mutable_direction()->set_z(direction.z());
    cone->set_max_angle(0.1);
    cone_answer.Clear();
    return client_->PlanGrasp(r, &cone_answer);
  };
  const grpc::Status about_f = with_cone(R_WL * X_LF.linear() * Eigen::Vector3d::UnitZ());
  ASSERT_TRUE(about_f.ok()) << about_f.error_message();
  EXPECT_EQ(cone_answer.status(), v1::PLAN_STATUS_OPTIMAL) << cone_answer.message();
  EXPECT_NEAR(cone_answer.dexterity(), b.dexterity(), 1e-6);
  // About the link's z: the fixed orientation's axis (F's z) is 0.4 rad away, and graspd says so.
  const grpc::Status about_l = with_cone(R_WL * Eigen::Vector3d::UnitZ());
  EXPECT_EQ(about_l.error_code(), StatusCode::INVALID_ARGUMENT) << about_l.error_message();
  EXPECT_NE(about_l.error_message().find("options.approach: the palm's approach axis at the human palm's "
                                         "orientation is 0.4 rad from options.approach.direction"),
            std::string::npos)
      << about_l.error_message();
}

// The paper's contacts lie 120 degrees apart on the equator of a sphere (centre (0, 0, 0.04),
// radius 0.04): with their outward normals the grasp is force-closure for μ = 0.5, not without
// friction, its ε grows with μ, and EvaluateDexterity at the answer gives the same quality.
TEST_F(Service, GraspQualityOfTheContactsWithNormals) {
  const auto with_normals = [](double mu, bool set_mu) {
    v1::PlanGraspRequest r = PaperRequest();
    for (v1::Contact& c : *r.mutable_contacts()) {
      c.mutable_normal()->set_x(c.position().x() / 0.04);
      c.mutable_normal()->set_y(c.position().y() / 0.04);
      c.mutable_normal()->set_z((c.position().z() - 0.04) / 0.04);
    }
    if (set_mu) r.mutable_options()->mutable_quality()->set_friction_coefficient(mu);
    return r;
  };
  v1::PlanGraspResponse plain, by_default, frictionless, rough;
  ASSERT_TRUE(client_->PlanGrasp(PaperRequest(), &plain).ok());
  EXPECT_FALSE(plain.has_quality());  // no normals, no measure
  ASSERT_TRUE(client_->PlanGrasp(with_normals(0.0, false), &by_default).ok());
  ASSERT_EQ(by_default.status(), v1::PLAN_STATUS_OPTIMAL);
  ASSERT_TRUE(by_default.has_quality());
  EXPECT_TRUE(by_default.quality().force_closure()) << by_default.quality().message();  // μ unset = 0.5
  EXPECT_GT(by_default.quality().epsilon(), 0.0);
  EXPECT_EQ(by_default.quality().contacts(), 3);
  EXPECT_EQ(by_default.quality().primitive_wrenches(), 24);
  EXPECT_NEAR(by_default.quality().characteristic_length(), 0.04, 1e-9);
  ASSERT_TRUE(client_->PlanGrasp(with_normals(0.0, true), &frictionless).ok());
  EXPECT_FALSE(frictionless.quality().force_closure());
  EXPECT_EQ(frictionless.quality().epsilon(), 0.0);
  EXPECT_FALSE(frictionless.quality().message().empty());
  ASSERT_TRUE(client_->PlanGrasp(with_normals(0.9, true), &rough).ok());
  EXPECT_GT(rough.quality().epsilon(), by_default.quality().epsilon());
  // The same contacts evaluated at the answer's palm pose: reached, the same measure.
  v1::EvaluateDexterityRequest e;
  e.mutable_hand()->set_hand_id("bh3");
  *e.mutable_palm_pose() = by_default.palm_pose();
  *e.mutable_contacts() = with_normals(0.0, false).contacts();
  v1::EvaluateDexterityResponse evaluated;
  ASSERT_TRUE(client_->EvaluateDexterity(e, &evaluated).ok());
  ASSERT_TRUE(evaluated.has_quality());
  EXPECT_EQ(evaluated.quality().contacts(), 3);
  EXPECT_NEAR(evaluated.quality().epsilon(), by_default.quality().epsilon(), 1e-12);
}

// The object over the wire: the paper scenario with its sphere answers OPTIMAL with
// every finger's clearance >= -1e-6 m and a lower DXT than without; without the object there is no
// clearance; contacts without normals take the sphere's surface normals for the quality (the same
// ε as the exact normals given); EvaluateDexterity at the answer's joints, the sphere in the palm
// frame, gives each fingertip's capsule end the link radius deep (no contact, so no exemption);
// and an old binary request that still carries display_object (field 5) is planned as before.
TEST_F(Service, TheObjectOverTheWire) {
  v1::PlanGraspRequest request = PaperRequest();
  v1::Sphere* sphere = request.mutable_object()->add_shapes()->mutable_sphere();
  sphere->mutable_center()->set_z(0.04);
  sphere->set_radius(0.04);
  // A budget of its own (graspd's largest), not --max-solve-time's 5 s cap: under a sanitizer the
  // object-aware plan takes longer than that, and the test counts what the search decides.
  request.mutable_options()->mutable_time_budget()->set_seconds(60);
  v1::PlanGraspResponse aware, plain;
  ASSERT_TRUE(client_->PlanGrasp(request, &aware).ok());
  ASSERT_TRUE(client_->PlanGrasp(PaperRequest(), &plain).ok());
  ASSERT_EQ(aware.status(), v1::PLAN_STATUS_OPTIMAL) << aware.message();
  ASSERT_TRUE(aware.has_clearance());
  EXPECT_GE(aware.clearance(), -1e-6);
  for (const v1::FingerResult& f : aware.fingers()) {
    ASSERT_TRUE(f.has_clearance()) << f.name();
    EXPECT_GE(f.clearance(), -1e-6) << f.name();
    EXPECT_TRUE(f.reached()) << f.name();
  }
  EXPECT_LT(aware.dexterity(), plain.dexterity());
  EXPECT_FALSE(plain.has_clearance());
  for (const v1::FingerResult& f : plain.fingers()) EXPECT_FALSE(f.has_clearance());

  v1::PlanGraspRequest with_normals = request;
  for (v1::Contact& c : *with_normals.mutable_contacts()) {
    c.mutable_normal()->set_x(c.position().x() / 0.04);
    c.mutable_normal()->set_y(c.position().y() / 0.04);
    c.mutable_normal()->set_z((c.position().z() - 0.04) / 0.04);
  }
  v1::PlanGraspResponse by_surface, by_normals;
  ASSERT_TRUE(client_->PlanGrasp(request, &by_surface).ok());
  ASSERT_TRUE(client_->PlanGrasp(with_normals, &by_normals).ok());
  ASSERT_TRUE(by_surface.has_quality());
  ASSERT_TRUE(by_normals.has_quality());
  EXPECT_NEAR(by_surface.quality().epsilon(), by_normals.quality().epsilon(), 1e-12);
  EXPECT_GT(by_surface.quality().epsilon(), 0.0);

  v1::EvaluateDexterityRequest e;
  e.mutable_hand()->set_hand_id("bh3");
  *e.mutable_joints() = aware.joints();
  const v1::Pose& pose = aware.palm_pose();
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  X_WL.linear() = Eigen::Quaterniond(pose.orientation().w(), pose.orientation().x(), pose.orientation().y(),
                                     pose.orientation().z())
                      .normalized()
                      .toRotationMatrix();
  X_WL.translation() << pose.position().x(), pose.position().y(), pose.position().z();
  const Eigen::Vector3d centre_L = X_WL.inverse() * Eigen::Vector3d(0.0, 0.0, 0.04);
  v1::Vector3* centre = e.mutable_object()->add_shapes()->mutable_sphere()->mutable_center();
  centre->set_x(centre_L.x()), centre->set_y(centre_L.y()), centre->set_z(centre_L.z());
  e.mutable_object()->mutable_shapes(0)->mutable_sphere()->set_radius(0.04);
  v1::EvaluateDexterityResponse evaluated;
  ASSERT_TRUE(client_->EvaluateDexterity(e, &evaluated).ok());
  ASSERT_EQ(evaluated.fingers_size(), 3);
  for (const v1::FingerResult& f : evaluated.fingers()) {
    ASSERT_TRUE(f.has_clearance()) << f.name();
    EXPECT_NEAR(f.clearance(), -0.008, 1e-6) << f.name() << ": the tip on the sphere, one link radius deep";
  }
  EXPECT_NEAR(evaluated.clearance(), -0.008, 1e-6);

  std::string old_bytes = PaperRequest().SerializeAsString();
  old_bytes += std::string("\x2a\x02\x0a\x00", 4);  // field 5 (display_object) holding an empty sphere
  v1::PlanGraspRequest old;
  ASSERT_TRUE(old.ParseFromString(old_bytes));
  v1::PlanGraspResponse old_answer;
  ASSERT_TRUE(client_->PlanGrasp(old, &old_answer).ok());
  EXPECT_EQ(old_answer.dexterity(), plain.dexterity());
  EXPECT_FALSE(old_answer.has_clearance());
}

// One request per validation rule: the status code and the field path at the start of the message.
struct Rule {
  const char* name;
  std::function<void(v1::PlanGraspRequest&)> mutate;
  StatusCode code;
  const char* message_prefix;
};

TEST_F(Service, EveryValidationRule) {
  const std::vector<Rule> rules = {
      {"non-finite contact", [](auto& r) { r.mutable_contacts(1)->mutable_position()->set_x(NAN); },
       StatusCode::INVALID_ARGUMENT, "contacts[1].position.x: not finite"},
      {"infinite normal", [](auto& r) { r.mutable_contacts(0)->mutable_normal()->set_z(INFINITY); },
       StatusCode::INVALID_ARGUMENT, "contacts[0].normal.z: not finite"},
      {"zero normal", [](auto& r) { r.mutable_contacts(1)->mutable_normal(); }, StatusCode::INVALID_ARGUMENT,
       "contacts[1].normal: expected a non-zero vector"},
      {"negative friction", [](auto& r) { r.mutable_options()->mutable_quality()->set_friction_coefficient(-0.1); },
       StatusCode::INVALID_ARGUMENT, "options.quality.friction_coefficient: expected >= 0"},
      {"two cone edges", [](auto& r) { r.mutable_options()->mutable_quality()->set_friction_cone_edges(2); },
       StatusCode::INVALID_ARGUMENT, "options.quality.friction_cone_edges: expected 3 to 64 (unset: 8), got 2"},
      {"zero cone edges", [](auto& r) { r.mutable_options()->mutable_quality()->set_friction_cone_edges(0); },
       StatusCode::INVALID_ARGUMENT, "options.quality.friction_cone_edges: expected 3 to 64 (unset: 8), got 0"},
      {"zero characteristic length",
       [](auto& r) { r.mutable_options()->mutable_quality()->set_characteristic_length(0); },
       StatusCode::INVALID_ARGUMENT,
       "options.quality.characteristic_length: expected > 0 (unset: the contacts' largest distance from their "
       "centroid), got 0"},
      {"unknown contact model",
       [](auto& r) { r.mutable_options()->mutable_quality()->set_contact_model(static_cast<v1::ContactModel>(9)); },
       StatusCode::INVALID_ARGUMENT, "options.quality.contact_model: unknown value 9"},
      {"too many wrenches",
       [](auto& r) {
         r.mutable_options()->mutable_quality()->set_friction_cone_edges(64);
         r.mutable_options()->mutable_quality()->set_contact_model(v1::CONTACT_MODEL_SOFT_FINGER);
       },
       StatusCode::INVALID_ARGUMENT,
       "options.quality.friction_cone_edges: 3 contacts x 64 edges x 2 (soft finger) = 384 primitive wrenches, "
       "over the limit of 128"},
      {"NaN characteristic length",
       [](auto& r) { r.mutable_options()->mutable_quality()->set_characteristic_length(NAN); },
       StatusCode::INVALID_ARGUMENT, "options.quality.characteristic_length: not finite"},
      {"missing position", [](auto& r) { r.mutable_contacts(2)->clear_position(); },
       StatusCode::INVALID_ARGUMENT, "contacts[2].position: missing"},
      {"unknown finger", [](auto& r) { r.mutable_contacts(0)->set_finger("ring"); },
       StatusCode::INVALID_ARGUMENT, "contacts[0].finger: unknown finger 'ring'"},
      {"unknown finger, a long name", [](auto& r) { r.mutable_contacts(0)->set_finger(std::string(5000, 'x')); },
       StatusCode::INVALID_ARGUMENT, "contacts[0].finger: unknown finger '"
       "xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx...(5000 bytes)'"},
      {"duplicate finger", [](auto& r) { r.mutable_contacts(2)->set_finger("thumb"); },
       StatusCode::INVALID_ARGUMENT, "contacts[2].finger: finger 'thumb' has two contacts"},
      {"no contacts", [](auto& r) { r.clear_contacts(); }, StatusCode::INVALID_ARGUMENT,
       "contacts: expected at least one"},
      {"missing hand", [](auto& r) { r.clear_hand(); }, StatusCode::INVALID_ARGUMENT, "hand: missing"},
      {"unknown hand id", [](auto& r) { r.mutable_hand()->set_hand_id("shadow"); }, StatusCode::NOT_FOUND,
       "hand.hand_id: no hand 'shadow'"},
      {"zero quaternion",
       [](auto& r) {
         auto* o = r.mutable_human()->mutable_palm_pose()->mutable_orientation();
         o->set_x(0), o->set_y(0), o->set_z(0), o->set_w(0);
       },
       StatusCode::INVALID_ARGUMENT, "human.palm_pose.orientation: not a unit quaternion"},
      {"non-unit quaternion",
       [](auto& r) { r.mutable_human()->mutable_palm_pose()->mutable_orientation()->set_w(1.5); },
       StatusCode::INVALID_ARGUMENT, "human.palm_pose.orientation: not a unit quaternion"},
      {"NaN quaternion",
       [](auto& r) { r.mutable_human()->mutable_palm_pose()->mutable_orientation()->set_y(NAN); },
       StatusCode::INVALID_ARGUMENT, "human.palm_pose.orientation.y: not finite"},
      {"missing palm pose", [](auto& r) { r.mutable_human()->clear_palm_pose(); },
       StatusCode::INVALID_ARGUMENT, "human.palm_pose: missing"},
      {"negative finger length", [](auto& r) { r.mutable_human()->set_finger_length(-1); },
       StatusCode::INVALID_ARGUMENT, "human.finger_length: expected > 0 (unset: from the landmarks), got -1"},
      {"zero reach", [](auto& r) { r.mutable_human()->set_reach(0); }, StatusCode::INVALID_ARGUMENT,
       "human.reach: expected > 0 (unset: from the landmarks), got 0"},
      {"no way to the scale",
       [](auto& r) {
         r.mutable_options()->clear_scale();
         r.mutable_human()->clear_reach();
       },
       StatusCode::INVALID_ARGUMENT, "options.scale: unset, so k is derived from the human hand"},
      {"negative scale", [](auto& r) { r.mutable_options()->set_scale(-2); }, StatusCode::INVALID_ARGUMENT,
       "options.scale: expected > 0 (unset: derived from the human hand), got -2"},
      {"zero scale", [](auto& r) { r.mutable_options()->set_scale(0); }, StatusCode::INVALID_ARGUMENT,
       "options.scale: expected > 0 (unset: derived from the human hand), got 0"},
      {"unknown solver", [](auto& r) { r.mutable_options()->set_solver(static_cast<v1::Solver>(99)); },
       StatusCode::INVALID_ARGUMENT, "options.solver: unknown value 99"},
      {"negative budget", [](auto& r) { r.mutable_options()->mutable_time_budget()->set_seconds(-1); },
       StatusCode::INVALID_ARGUMENT, "options.time_budget: expected a non-negative duration"},
      {"too many starts", [](auto& r) { r.mutable_options()->set_num_starts(5000); },
       StatusCode::INVALID_ARGUMENT, "options.num_starts: expected 1 to 1000 (unset: the solver's default), got 5000"},
      {"zero starts", [](auto& r) { r.mutable_options()->set_num_starts(0); }, StatusCode::INVALID_ARGUMENT,
       "options.num_starts: expected 1 to 1000 (unset: the solver's default), got 0"},
      {"malformed inline URDF",
       [](auto& r) {
         auto* d = r.mutable_hand()->mutable_description();
         d->set_id("broken");
         d->set_urdf("<robot name='x'><link name='palm'>");
         d->set_palm_link("palm");
         d->add_fingers()->set_name("f");
         d->mutable_fingers(0)->set_tip_link("tip");
       },
       StatusCode::INVALID_ARGUMENT, "hand.description.urdf: malformed"},
      {"URDF file over the wire",
       [](auto& r) {
         auto* d = r.mutable_hand()->mutable_description();
         d->set_id("sneaky");
         d->set_urdf_file("/etc/passwd");
       },
       StatusCode::INVALID_ARGUMENT, "hand.description.urdf_file: not accepted over the wire"},
      {"oversize URDF",
       [](auto& r) {
         auto* d = r.mutable_hand()->mutable_description();
         d->set_id("big");
         d->set_urdf(std::string(1100000, ' '));
       },
       StatusCode::INVALID_ARGUMENT, "hand.description.urdf: 1100000 bytes, over the limit of 1048576"},
      {"too many contacts",
       [](auto& r) {
         for (int i = 0; i < 40; ++i) *r.add_contacts() = r.contacts(0);
       },
       StatusCode::INVALID_ARGUMENT, "contacts: at most 32 contacts, got 43"},
      {"oversize message",
       [](auto& r) {
         auto* d = r.mutable_hand()->mutable_description();
         d->set_id("huge");
         d->set_urdf(std::string(5 << 20, ' '));
       },
       StatusCode::RESOURCE_EXHAUSTED, ""},
      {"warm start without palm pose", [](auto& r) { r.mutable_options()->mutable_warm_start(); },
       StatusCode::INVALID_ARGUMENT, "options.warm_start.palm_pose: missing"},
      {"warm start missing joints",
       [](auto& r) {
         auto* w = r.mutable_options()->mutable_warm_start();
         *w->mutable_palm_pose() = r.human().palm_pose();
         w->add_joints()->set_name("thumb_lateral");
       },
       StatusCode::INVALID_ARGUMENT, "options.warm_start.joints: missing joint 'thumb_flex1'"},
      {"landmarks: not 21", [](auto& r) { r.mutable_human()->add_landmarks(); }, StatusCode::INVALID_ARGUMENT,
       "human.landmarks: expected the 21 MediaPipe hand landmarks, got 1"},
      {"finger_map: unspecified human finger",
       [](auto& r) {
         for (int i = 0; i < 21; ++i) r.mutable_human()->add_landmarks();
         (*r.mutable_human()->mutable_finger_map())["thumb"] = v1::HUMAN_FINGER_UNSPECIFIED;
       },
       StatusCode::INVALID_ARGUMENT,
       "human.finger_map[\"thumb\"]: HUMAN_FINGER_UNSPECIFIED: name the human finger"},
      {"finger_map: unknown human finger value",
       [](auto& r) {
         for (int i = 0; i < 21; ++i) r.mutable_human()->add_landmarks();
         (*r.mutable_human()->mutable_finger_map())["thumb"] = static_cast<v1::HumanFinger>(9);
       },
       StatusCode::INVALID_ARGUMENT, "human.finger_map[\"thumb\"]: unknown value 9"},
      {"finger_map without landmarks",
       [](auto& r) { (*r.mutable_human()->mutable_finger_map())["thumb"] = v1::HUMAN_FINGER_THUMB; },
       StatusCode::INVALID_ARGUMENT, "human.finger_map: given without human.landmarks"},
      {"degenerate landmarks",
       [](auto& r) {
         r.clear_contacts();
         for (int i = 0; i < 21; ++i) r.mutable_human()->add_landmarks();
       },
       StatusCode::INVALID_ARGUMENT, "human.landmarks: wrist (0) and middle MCP (9) coincide"},
      {"max_joint_step negative", [](auto& r) { r.mutable_options()->set_max_joint_step(-1.0); },
       StatusCode::INVALID_ARGUMENT, "options.max_joint_step:"},
      // A subnormal bound once made the step rows infinite, and MUMPS corrupt the heap (fuzzing).
      {"max_joint_step tiny", [](auto& r) { r.mutable_options()->set_max_joint_step(1.4e-315); },
       StatusCode::INVALID_ARGUMENT, "options.max_joint_step: expected at least 1e-06 (unset: no bound)"},
      {"max_joint_step zero", [](auto& r) { r.mutable_options()->set_max_joint_step(0.0); },
       StatusCode::INVALID_ARGUMENT, "options.max_joint_step: expected at least 1e-06 (unset: no bound), got 0"},
      {"free orientation bound negative",
       [](auto& r) {
         r.mutable_options()->set_orientation_mode(v1::ORIENTATION_MODE_FREE);
         r.mutable_options()->set_max_orientation_change(-0.1);
       },
       StatusCode::INVALID_ARGUMENT, "options.max_orientation_change: expected 0 to 3 rad"},
      {"free orientation bound beyond 3 rad",
       [](auto& r) {
         r.mutable_options()->set_orientation_mode(v1::ORIENTATION_MODE_FREE);
         r.mutable_options()->set_max_orientation_change(M_PI);
       },
       StatusCode::INVALID_ARGUMENT, "options.max_orientation_change: expected 0 to 3 rad"},
      {"free orientation bound not finite",
       [](auto& r) { r.mutable_options()->set_max_orientation_change(NAN); },
       StatusCode::INVALID_ARGUMENT, "options.max_orientation_change: not finite"},
      {"free orientation with the penalty baseline",
       [](auto& r) {
         r.mutable_options()->set_orientation_mode(v1::ORIENTATION_MODE_FREE);
         r.mutable_options()->set_max_orientation_change(0.2);
         r.mutable_options()->set_solver(v1::SOLVER_PENALTY);
       },
       StatusCode::INVALID_ARGUMENT, "options.orientation_mode: a free orientation needs an NLP solver"},
      {"object sphere: zero radius",
       [](auto& r) { r.mutable_object()->add_shapes()->mutable_sphere()->set_radius(0.0); },
       StatusCode::INVALID_ARGUMENT, "object.shapes[0].sphere.radius: expected > 0 m"},
      {"object sphere: NaN centre",
       [](auto& r) {
         auto* sphere = r.mutable_object()->add_shapes()->mutable_sphere();
         sphere->set_radius(0.04);
         sphere->mutable_center()->set_y(NAN);
       },
       StatusCode::INVALID_ARGUMENT, "object.shapes[0].sphere.center.y: not finite"},
      {"object box: huge edge (second shape)",
       [](auto& r) {
         r.mutable_object()->add_shapes()->mutable_sphere()->set_radius(0.04);
         auto* size = r.mutable_object()->add_shapes()->mutable_box()->mutable_size();
         size->set_x(0.1), size->set_y(0.1), size->set_z(2e3);
       },
       StatusCode::INVALID_ARGUMENT, "object.shapes[1].box.size.z: expected at most 1000 m"},
      {"object box: negative edge",
       [](auto& r) {
         auto* size = r.mutable_object()->add_shapes()->mutable_box()->mutable_size();
         size->set_x(-0.1), size->set_y(0.1), size->set_z(0.1);
       },
       StatusCode::INVALID_ARGUMENT, "object.shapes[0].box.size.x: expected > 0 m"},
      {"object box: bad orientation",
       [](auto& r) {
         auto* box = r.mutable_object()->add_shapes()->mutable_box();
         box->mutable_pose()->mutable_orientation()->set_w(2.0);
         box->mutable_size()->set_x(0.1), box->mutable_size()->set_y(0.1), box->mutable_size()->set_z(0.1);
       },
       StatusCode::INVALID_ARGUMENT, "object.shapes[0].box.pose.orientation: not a unit quaternion"},
      {"object capsule: infinite end",
       [](auto& r) {
         auto* capsule = r.mutable_object()->add_shapes()->mutable_capsule();
         capsule->set_radius(0.01);
         capsule->mutable_b()->set_x(INFINITY);
       },
       StatusCode::INVALID_ARGUMENT, "object.shapes[0].capsule.b.x: not finite"},
      {"object capsule: negative radius",
       [](auto& r) {
         auto* capsule = r.mutable_object()->add_shapes()->mutable_capsule();
         capsule->mutable_b()->set_x(0.05);
         capsule->set_radius(-0.01);
       },
       StatusCode::INVALID_ARGUMENT, "object.shapes[0].capsule.radius: expected > 0 m"},
      {"object capsule: 2 km long",
       [](auto& r) {
         auto* capsule = r.mutable_object()->add_shapes()->mutable_capsule();
         capsule->mutable_a()->set_x(-1e3), capsule->mutable_b()->set_x(1e3);
         capsule->set_radius(0.01);
       },
       StatusCode::INVALID_ARGUMENT, "object.shapes[0].capsule: a segment longer than 1000 m"},
      {"object shape without a shape", [](auto& r) { r.mutable_object()->add_shapes(); },
       StatusCode::INVALID_ARGUMENT, "object.shapes[0]: no shape"},
      {"object with 17 shapes",
       [](auto& r) {
         for (int i = 0; i < 17; ++i) r.mutable_object()->add_shapes()->mutable_sphere()->set_radius(0.01);
       },
       StatusCode::INVALID_ARGUMENT, "object.shapes: at most 16 shapes, got 17"},
      {"object clearance: negative", [](auto& r) { r.mutable_options()->set_object_clearance(-1e-3); },
       StatusCode::INVALID_ARGUMENT, "options.object_clearance: expected 0 to 0.1"},
      {"object clearance: NaN", [](auto& r) { r.mutable_options()->set_object_clearance(NAN); },
       StatusCode::INVALID_ARGUMENT, "options.object_clearance: not finite"},
      {"object clearance: 1 m", [](auto& r) { r.mutable_options()->set_object_clearance(1.0); },
       StatusCode::INVALID_ARGUMENT, "options.object_clearance: expected 0 to 0.1"},
      {"pre-grasp distance: negative", [](auto& r) { r.mutable_options()->set_pre_grasp_distance(-0.01); },
       StatusCode::INVALID_ARGUMENT, "options.pre_grasp_distance: expected 0 (none) to 0.1"},
      {"pre-grasp distance: NaN", [](auto& r) { r.mutable_options()->set_pre_grasp_distance(NAN); },
       StatusCode::INVALID_ARGUMENT, "options.pre_grasp_distance: not finite"},
      {"optimality tolerance: 0", [](auto& r) { r.mutable_options()->set_optimality_tolerance(0); },
       StatusCode::INVALID_ARGUMENT, "options.optimality_tolerance: expected 1e-06 to 1 (unset: 0.001), got 0"},
      {"optimality tolerance: NaN", [](auto& r) { r.mutable_options()->set_optimality_tolerance(NAN); },
       StatusCode::INVALID_ARGUMENT, "options.optimality_tolerance: not finite"},
      {"optimality tolerance: 2", [](auto& r) { r.mutable_options()->set_optimality_tolerance(2); },
       StatusCode::INVALID_ARGUMENT, "options.optimality_tolerance: expected 1e-06 to 1"},
      {"no human hand: a scale", [](auto& r) { r.clear_human(); r.mutable_options()->set_scale(1.2); },
       StatusCode::INVALID_ARGUMENT, "options.scale: the human-to-robot scale of eq. (4): the request has no human hand"},
      {"no human hand: FIXED",
       [](auto& r) {
         r.clear_human();
         r.mutable_options()->clear_scale();
         r.mutable_options()->set_orientation_mode(v1::ORIENTATION_MODE_FIXED);
       },
       StatusCode::INVALID_ARGUMENT,
       "options.orientation_mode: ORIENTATION_MODE_FIXED keeps the human palm's orientation: the request has no "
       "human hand"},
      {"no human hand: an orientation bound",
       [](auto& r) {
         r.clear_human();
         r.mutable_options()->clear_scale();
         r.mutable_options()->set_orientation_mode(v1::ORIENTATION_MODE_FREE);
         r.mutable_options()->set_max_orientation_change(0.5);
       },
       StatusCode::INVALID_ARGUMENT, "options.max_orientation_change: bounds the turn from the human palm's orientation"},
      {"no human hand: the penalty baseline",
       [](auto& r) {
         r.clear_human();
         r.mutable_options()->clear_scale();
         r.mutable_options()->set_solver(v1::SOLVER_PENALTY);
       },
       StatusCode::INVALID_ARGUMENT, "options.solver: the penalty baseline needs the human hand"},
      {"bound boxes: 0", [](auto& r) { r.mutable_options()->set_max_bound_boxes(0); },
       StatusCode::INVALID_ARGUMENT, "options.max_bound_boxes: expected 1 to 20000 (unset: 4000), got 0"},
      {"bound boxes: too many", [](auto& r) { r.mutable_options()->set_max_bound_boxes(20001); },
       StatusCode::INVALID_ARGUMENT, "options.max_bound_boxes: expected 1 to 20000 (unset: 4000), got 20001"},
      {"max grasps: negative", [](auto& r) { r.mutable_options()->set_max_grasps(-1); },
       StatusCode::INVALID_ARGUMENT, "options.max_grasps: expected 1 to 32 (unset: 1), got -1"},
      {"max grasps: 0", [](auto& r) { r.mutable_options()->set_max_grasps(0); },
       StatusCode::INVALID_ARGUMENT, "options.max_grasps: expected 1 to 32 (unset: 1), got 0"},
      {"max grasps: 33", [](auto& r) { r.mutable_options()->set_max_grasps(33); },
       StatusCode::INVALID_ARGUMENT, "options.max_grasps: expected 1 to 32 (unset: 1), got 33"},
      {"grasp separation: NaN position",
       [](auto& r) { r.mutable_options()->mutable_min_grasp_separation()->set_position(NAN); },
       StatusCode::INVALID_ARGUMENT, "options.min_grasp_separation.position: not finite"},
      {"grasp separation: negative position",
       [](auto& r) { r.mutable_options()->mutable_min_grasp_separation()->set_position(-0.01); },
       StatusCode::INVALID_ARGUMENT, "options.min_grasp_separation.position: expected 0 to 1 m"},
      {"grasp separation: 4 rad",
       [](auto& r) { r.mutable_options()->mutable_min_grasp_separation()->set_orientation(4.0); },
       StatusCode::INVALID_ARGUMENT, "options.min_grasp_separation.orientation: expected 0 to pi rad"},
      {"palm region with the penalty baseline",
       [](auto& r) {
         r.mutable_options()->set_solver(v1::SOLVER_PENALTY);
         r.mutable_options()->mutable_palm_region()->mutable_lower()->set_x(-1);
         r.mutable_options()->mutable_palm_region()->mutable_upper()->set_x(1);
       },
       StatusCode::INVALID_ARGUMENT, "options.palm_region: needs an NLP solver: SOLVER_PENALTY"},
      {"palm region without upper",
       [](auto& r) { r.mutable_options()->mutable_palm_region()->mutable_lower(); },
       StatusCode::INVALID_ARGUMENT, "options.palm_region.upper: missing"},
      {"palm region empty on y",
       [](auto& r) {
         auto* region = r.mutable_options()->mutable_palm_region();
         region->mutable_lower()->set_x(-1);
         region->mutable_upper()->set_x(1);
         region->mutable_upper()->set_z(1);
       },
       StatusCode::INVALID_ARGUMENT, "options.palm_region.upper.y: must exceed lower.y by at least"},
      {"palm region corner not finite",
       [](auto& r) {
         r.mutable_options()->mutable_palm_region()->mutable_lower()->set_z(NAN);
         r.mutable_options()->mutable_palm_region()->mutable_upper();
       },
       StatusCode::INVALID_ARGUMENT, "options.palm_region.lower.z: not finite"},
      {"approach with the penalty baseline",
       [](auto& r) {
         r.mutable_options()->set_solver(v1::SOLVER_PENALTY);
         r.mutable_options()->mutable_approach()->mutable_direction()->set_z(1);
         r.mutable_options()->mutable_approach()->set_max_angle(0.5);
       },
       StatusCode::INVALID_ARGUMENT, "options.approach: needs an NLP solver: SOLVER_PENALTY"},
      {"approach direction zero",
       [](auto& r) { r.mutable_options()->mutable_approach()->set_max_angle(0.5); },
       StatusCode::INVALID_ARGUMENT, "options.approach.direction: expected a non-zero vector"},
      {"approach max_angle zero",
       [](auto& r) { r.mutable_options()->mutable_approach()->mutable_direction()->set_z(1); },
       StatusCode::INVALID_ARGUMENT, "options.approach.max_angle: expected more than 0 and at most pi rad"},
      {"approach palm axis zero",
       [](auto& r) {
         r.mutable_options()->mutable_approach()->mutable_direction()->set_z(1);
         r.mutable_options()->mutable_approach()->set_max_angle(0.5);
         r.mutable_options()->mutable_approach()->mutable_palm_axis();
       },
       StatusCode::INVALID_ARGUMENT, "options.approach.palm_axis: expected a non-zero vector"},
  };
  for (const Rule& rule : rules) {
    v1::PlanGraspRequest request = PaperRequest();
    rule.mutate(request);
    v1::PlanGraspResponse response;
    const grpc::Status s = client_->PlanGrasp(request, &response);
    EXPECT_EQ(s.error_code(), rule.code) << rule.name << ": " << s.error_message();
    EXPECT_EQ(s.error_message().rfind(rule.message_prefix, 0), 0u) << rule.name << ": " << s.error_message();
  }

  // EvaluateDexterity has rules of its own.
  v1::PlanGraspResponse answer;
  ASSERT_TRUE(client_->PlanGrasp(PaperRequest(), &answer).ok());
  const std::vector<std::pair<std::function<void(v1::EvaluateDexterityRequest&)>, std::string>>
      evaluate_rules = {
          {[](auto& e) { e.mutable_joints()->RemoveLast(); }, "joints: missing joint 'middle_flex2'"},
          {[](auto& e) { e.mutable_joints(0)->set_name("nope"); }, "joints[0].name: unknown joint 'nope'"},
          {[](auto& e) { e.mutable_joints(1)->set_name(e.joints(0).name()); },
           "joints[1].name: joint 'thumb_lateral' given twice"},
          {[](auto& e) { e.mutable_joints(3)->set_position(NAN); }, "joints[3].position: not finite"},
          {[](auto& e) { e.mutable_palm_pose(); },
           "joints: give either joints, or palm_pose with contacts, not both"},
          {[](auto& e) { e.clear_joints(); }, "joints: expected every joint, or palm_pose with contacts"},
          // The object's and the contacts' rules are the plan's (grasp/validate.h), here too.
          {[](auto& e) { e.mutable_object()->add_shapes()->mutable_sphere()->set_radius(0.0); },
           "object.shapes[0].sphere.radius: expected > 0 m, got 0"},
          {[](auto& e) {
             auto* capsule = e.mutable_object()->add_shapes()->mutable_capsule();
             capsule->mutable_a()->set_y(-800.0), capsule->mutable_b()->set_y(800.0);
             capsule->set_radius(0.01);
           },
           "object.shapes[0].capsule: a segment longer than 1000 m"},
          {[](auto& e) {
             e.clear_joints();
             *e.mutable_palm_pose() = PaperRequest().human().palm_pose();
             *e.add_contacts() = PaperRequest().contacts(0);
             e.mutable_contacts(0)->set_finger(std::string(5000, 'x'));
           },
           "contacts[0].finger: unknown finger 'xxxxxxxx"},
      };
  for (const auto& [mutate, prefix] : evaluate_rules) {
    v1::EvaluateDexterityRequest request = EvaluateAnswer(answer);
    mutate(request);
    v1::EvaluateDexterityResponse response;
    const grpc::Status s = client_->EvaluateDexterity(request, &response);
    EXPECT_EQ(s.error_code(), StatusCode::INVALID_ARGUMENT) << prefix << ": " << s.error_message();
    EXPECT_EQ(s.error_message().rfind(prefix, 0), 0u) << s.error_message();
    EXPECT_LT(s.error_message().size(), 400u) << "a client's name is cut in the message";
  }
  ExpectHealthy(*client_);  // nothing of that hurt the server
  EXPECT_TRUE(server_->Alive());
}

// options.palm_region over the wire: a 20 mm box 15 mm beside the paper scenario's answer (so it
// excludes it) gives an OPTIMAL answer inside the box, on the contacts; a box 0.5 m away answers
// UNREACHABLE naming the region; the server stays healthy.
// options.certify over the wire: the bound, gap and box count in stats; a proven-empty space
// answers UNREACHABLE with the bound −∞ and the fingers named; without the option, no bound.
TEST_F(Service, CertificateOverTheWire) {
  v1::PlanGraspResponse plain;
  ASSERT_TRUE(client_->PlanGrasp(PaperRequest(), &plain).ok());
  EXPECT_FALSE(plain.stats().has_dexterity_bound());
  EXPECT_FALSE(plain.stats().certified());
  v1::PlanGraspRequest request = PaperRequest();
  request.mutable_options()->set_certify(true);
  request.mutable_options()->set_max_bound_boxes(300);
  v1::PlanGraspResponse certified;
  ASSERT_TRUE(client_->PlanGrasp(request, &certified).ok());
  ASSERT_EQ(certified.status(), v1::PLAN_STATUS_OPTIMAL) << certified.message();
  ASSERT_TRUE(certified.stats().has_dexterity_bound());
  EXPECT_GE(certified.stats().dexterity_bound(), certified.dexterity());
  ASSERT_TRUE(certified.stats().has_optimality_gap());
  EXPECT_NEAR(certified.stats().optimality_gap(), certified.stats().dexterity_bound() - certified.dexterity(), 1e-12);
  EXPECT_GT(certified.stats().bound_boxes(), 0);
  EXPECT_LE(certified.stats().bound_boxes(), 300);
  EXPECT_EQ(certified.stats().certified(), certified.stats().optimality_gap() <= 1e-3);
  EXPECT_NE(certified.message().find(certified.stats().certified() ? ", certified" : "not certified"), std::string::npos)
      << certified.message();
  v1::PlanGraspRequest far = request;
  auto* region = far.mutable_options()->mutable_palm_region();
  region->mutable_lower()->set_x(1.0);
  region->mutable_lower()->set_y(1.0);
  region->mutable_lower()->set_z(1.0);
  region->mutable_upper()->set_x(1.1);
  region->mutable_upper()->set_y(1.1);
  region->mutable_upper()->set_z(1.1);
  v1::PlanGraspResponse none;
  ASSERT_TRUE(client_->PlanGrasp(far, &none).ok());
  EXPECT_EQ(none.status(), v1::PLAN_STATUS_UNREACHABLE);
  EXPECT_TRUE(none.stats().certified());
  EXPECT_EQ(none.stats().dexterity_bound(), -std::numeric_limits<double>::infinity());
  EXPECT_FALSE(none.stats().has_optimality_gap());
  EXPECT_EQ(none.stats().unreachable_fingers_size(), 3);
  EXPECT_NE(none.message().find("proven: no posture"), std::string::npos) << none.message();
}

// An arm planner's request: the paper's contacts and no human hand (nor the options that belong to
// one). The answer is OPTIMAL, every fingertip on its contact, and says there was no human hand;
// with options.certify it has a bound.
TEST_F(Service, ArmPlannerRequestWithoutAHumanHand) {
  v1::PlanGraspRequest request = PaperRequest();
  request.clear_human();
  request.mutable_options()->clear_scale();
  request.mutable_options()->clear_orientation_mode();
  request.mutable_options()->set_max_orientation_change(0.0);
  v1::PlanGraspResponse answer;
  const grpc::Status status = client_->PlanGrasp(request, &answer);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(answer.status(), v1::PLAN_STATUS_OPTIMAL) << answer.message();
  EXPECT_NE(answer.message().find("no human hand"), std::string::npos) << answer.message();
  EXPECT_GT(answer.dexterity(), 0.0);
  for (const auto& f : answer.fingers()) EXPECT_TRUE(f.reached()) << f.name();
  request.mutable_options()->set_certify(true);
  request.mutable_options()->set_max_bound_boxes(200);
  v1::PlanGraspResponse certified;
  ASSERT_TRUE(client_->PlanGrasp(request, &certified).ok());
  ASSERT_TRUE(certified.stats().has_dexterity_bound()) << certified.message();
  EXPECT_GE(certified.stats().dexterity_bound(), certified.dexterity());
  ExpectHealthy(*client_);
}

TEST_F(Service, PalmRegionOverTheWire) {
  v1::PlanGraspResponse today;
  ASSERT_TRUE(client_->PlanGrasp(PaperRequest(), &today).ok());
  ASSERT_EQ(today.status(), v1::PLAN_STATUS_OPTIMAL);
  const auto& p = today.palm_pose().position();
  const auto box = [&](double dx, double dz, v1::PlanGraspRequest& r) {
    auto* region = r.mutable_options()->mutable_palm_region();
    region->mutable_lower()->set_x(p.x() + dx - 0.01);
    region->mutable_lower()->set_y(p.y() - 0.01);
    region->mutable_lower()->set_z(p.z() + dz - 0.01);
    region->mutable_upper()->set_x(p.x() + dx + 0.01);
    region->mutable_upper()->set_y(p.y() + 0.01);
    region->mutable_upper()->set_z(p.z() + dz + 0.01);
  };
  v1::PlanGraspRequest beside = PaperRequest();
  box(0.015, 0.0, beside);
  v1::PlanGraspResponse inside;
  ASSERT_TRUE(client_->PlanGrasp(beside, &inside).ok());
  EXPECT_EQ(inside.status(), v1::PLAN_STATUS_OPTIMAL) << inside.message();
  ExpectOnContacts(beside, inside);
  const auto& q = inside.palm_pose().position();
  const auto& lo = beside.options().palm_region().lower();
  const auto& hi = beside.options().palm_region().upper();
  EXPECT_GE(q.x(), lo.x() - kRegionTolerance);
  EXPECT_LE(q.x(), hi.x() + kRegionTolerance);
  EXPECT_GE(q.y(), lo.y() - kRegionTolerance);
  EXPECT_LE(q.y(), hi.y() + kRegionTolerance);
  EXPECT_GE(q.z(), lo.z() - kRegionTolerance);
  EXPECT_LE(q.z(), hi.z() + kRegionTolerance);
  EXPECT_LT(inside.dexterity(), today.dexterity()) << "the box excludes the unconstrained optimum";
  EXPECT_NE(inside.message().find("inside options.palm_region"), std::string::npos) << inside.message();

  v1::PlanGraspRequest away = PaperRequest();
  box(0.0, 0.5, away);
  // Few starts, no Ipopt fallback: the search for what cannot be reached (and which contacts are
  // at fault) then ends far within graspd's 5 s cap on a solve without a budget, even under a
  // sanitizer (with the defaults it took 30 starts, 0.3 s here and over 5 s under ASan).
  away.mutable_options()->set_solver(v1::SOLVER_INTERIOR_POINT);
  away.mutable_options()->set_num_starts(2);
  v1::PlanGraspResponse unreachable;
  ASSERT_TRUE(client_->PlanGrasp(away, &unreachable).ok());
  EXPECT_EQ(unreachable.status(), v1::PLAN_STATUS_UNREACHABLE) << unreachable.message();
  EXPECT_NE(unreachable.message().find("options.palm_region"), std::string::npos) << unreachable.message();
  ExpectHealthy(*client_);
}

// options.max_grasps over the wire: the first of seeded random bh3 cases (the orientation free
// within 0.3 rad) for which the core in this process finds alternatives is sent to graspd; its
// answer and every alternative must be those the core in this process finds for the request as it
// crosses the wire (the human palm as a quaternion: the last bits of its rotation differ from the
// case's, and where an optimum is near the separation between grasps, so may the alternatives),
// each OPTIMAL, on its contacts by this test's own kinematics and within limits, the search for
// them run to its end. A budget of its own (graspd's largest): --max-solve-time's 5 s cap would
// end the search for alternatives early under a sanitizer. The default (max_grasps unset) sends
// none.
TEST_F(Service, SeveralGraspsOverTheWire) {
  const HandModelPtr bh3 = MakeBh3Hand();
  const testing::CaseWithAlternatives found = testing::FirstCaseWithAlternatives(*bh3, 31);
  const PlanRequest& local = found.request;
  PlanResult expected = found.result;
  ASSERT_FALSE(expected.alternatives.empty()) << "no seeded case with alternatives";
  v1::PlanGraspRequest request;
  request.mutable_hand()->set_hand_id("bh3");
  for (const ContactPoint& c : local.contacts) {
    v1::Contact* out = request.add_contacts();
    out->set_finger(c.finger);
    out->mutable_position()->set_x(c.p_WC.x());
    out->mutable_position()->set_y(c.p_WC.y());
    out->mutable_position()->set_z(c.p_WC.z());
  }
  const Eigen::Quaterniond h(local.human->X_WH.linear());
  v1::Pose* palm = request.mutable_human()->mutable_palm_pose();
  palm->mutable_position()->set_x(local.human->X_WH.translation().x());
  palm->mutable_position()->set_y(local.human->X_WH.translation().y());
  palm->mutable_position()->set_z(local.human->X_WH.translation().z());
  palm->mutable_orientation()->set_w(h.w());
  palm->mutable_orientation()->set_x(h.x());
  palm->mutable_orientation()->set_y(h.y());
  palm->mutable_orientation()->set_z(h.z());
  request.mutable_options()->set_scale(local.options.scale);
  request.mutable_options()->set_orientation_mode(v1::ORIENTATION_MODE_FREE);
  request.mutable_options()->set_max_orientation_change(0.3);
  request.mutable_options()->mutable_time_budget()->set_seconds(60);

  v1::PlanGraspResponse one;
  ASSERT_TRUE(client_->PlanGrasp(request, &one).ok());
  EXPECT_EQ(one.alternatives_size(), 0);
  EXPECT_EQ(one.stats().alternatives_termination(), v1::TERMINATION_UNSPECIFIED);
  request.mutable_options()->set_max_grasps(5);
  expected = PlanGrasp(*bh3, grasp::wire::FromProto(request, *bh3));
  ASSERT_EQ(expected.stats.alternatives_stopped, Termination::kConverged) << expected.message;
  v1::PlanGraspResponse response;
  const grpc::Status s = client_->PlanGrasp(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_EQ(response.status(), v1::PLAN_STATUS_OPTIMAL) << response.message();
  EXPECT_EQ(response.stats().alternatives_termination(), v1::TERMINATION_CONVERGED) << response.message();
  EXPECT_GE(response.dexterity(), one.dexterity());
  EXPECT_NEAR(response.dexterity(), expected.dexterity, 1e-9);
  ASSERT_EQ(response.alternatives_size(), static_cast<int>(expected.alternatives.size())) << response.message();
  double previous = response.dexterity();
  for (int a = 0; a < response.alternatives_size(); ++a) {
    const v1::GraspAlternative& g = response.alternatives(a);
    EXPECT_EQ(g.status(), v1::PLAN_STATUS_OPTIMAL);
    EXPECT_NEAR(g.dexterity(), expected.alternatives[a].dexterity, 1e-9) << "alternative " << a;
    EXPECT_LE(g.dexterity(), previous) << "alternative " << a;
    previous = g.dexterity();
    v1::PlanGraspResponse as_answer;  // the alternative's joints and palm in an answer's fields
    *as_answer.mutable_palm_pose() = g.palm_pose();
    *as_answer.mutable_joints() = g.joints();
    as_answer.set_dexterity(g.dexterity());
    ExpectOnContacts(request, as_answer);
    EXPECT_EQ(g.fingers_size(), 3);
    ASSERT_TRUE(g.has_pre_grasp()) << "alternative " << a;
    EXPECT_EQ(g.pre_grasp().reached(), expected.alternatives[a].pre_grasp->reached);
    EXPECT_EQ(g.pre_grasp().joints_size(), bh3->num_joints());
  }
  // The answer's pre-grasp (unset pre_grasp_distance: 20 mm for PlanGrasp), as in this process.
  ASSERT_TRUE(response.has_pre_grasp());
  ASSERT_TRUE(expected.pre_grasp.has_value());
  EXPECT_EQ(response.pre_grasp().reached(), expected.pre_grasp->reached);
  ASSERT_EQ(response.pre_grasp().tip_positions_size(), 3);
  for (int k = 0; k < 3; ++k) {
    const v1::Vector3& t = response.pre_grasp().tip_positions(k);
    EXPECT_LE((Eigen::Vector3d(t.x(), t.y(), t.z()) - expected.pre_grasp->p_WT[k]).norm(), 1e-9) << k;
  }
  const v1::Vector3& a = response.pre_grasp().approach_direction();
  EXPECT_NEAR(Eigen::Vector3d(a.x(), a.y(), a.z()).norm(), 1.0, 1e-12);
  request.mutable_options()->set_pre_grasp_distance(0.0);  // none
  ASSERT_TRUE(client_->PlanGrasp(request, &response).ok());
  EXPECT_FALSE(response.has_pre_grasp());
}

// A 1 ms deadline: the client gives up (DEADLINE_EXCEEDED), and graspd — whether or not the call
// reached it in time — never answers it with a plan: no log line for the call with code=0 (one
// with a deadline error, or none when gRPC dropped the call before its handler). graspd then
// serves the next call. (How graspd stops a solve at the deadline: CancelAndDeadlineStopTheSolve.)
TEST_F(Service, OneMillisecondDeadline) {
  client::CallOptions options;
  options.timeout = std::chrono::milliseconds(1);
  options.request_id = "one-millisecond";
  v1::PlanGraspResponse response;
  const grpc::Status s = client_->PlanGrasp(PaperRequest(), &response, options);
  EXPECT_EQ(s.error_code(), StatusCode::DEADLINE_EXCEEDED) << s.error_message();
  ExpectHealthy(*client_);
  ASSERT_TRUE(client_->PlanGrasp(PaperRequest(), &response).ok());
  EXPECT_EQ(response.status(), v1::PLAN_STATUS_OPTIMAL);
  std::istringstream log(server_->log());
  for (std::string line; std::getline(log, line);) {
    if (line.find("request_id=one-millisecond ") == std::string::npos) continue;
    EXPECT_EQ(line.find(" code=0 "), std::string::npos) << line;
    EXPECT_NE(line.find("error=\"deadline"), std::string::npos) << line;
  }
}

// Requests that differ: the paper's contacts turned about the sphere's axis, one start each.
std::vector<v1::PlanGraspRequest> VariedRequests(int n) {
  std::vector<v1::PlanGraspRequest> out;
  for (int i = 0; i < n; ++i) {
    v1::PlanGraspRequest r = PaperRequest();
    const double a = 0.05 * (i - n / 2);
    for (v1::Contact& c : *r.mutable_contacts()) {
      const double x = c.position().x(), y = c.position().y();
      c.mutable_position()->set_x(std::cos(a) * x - std::sin(a) * y);
      c.mutable_position()->set_y(std::sin(a) * x + std::cos(a) * y);
    }
    r.mutable_options()->set_num_starts(1);
    out.push_back(r);
  }
  return out;
}

TEST_F(Service, SixteenConcurrentClientsAgreeWithSequentialAnswers) {
  const std::vector<v1::PlanGraspRequest> requests = VariedRequests(10);
  std::vector<v1::PlanGraspResponse> sequential(requests.size());
  for (size_t i = 0; i < requests.size(); ++i) {
    ASSERT_TRUE(client_->PlanGrasp(requests[i], &sequential[i]).ok());
    EXPECT_EQ(sequential[i].status(), v1::PLAN_STATUS_OPTIMAL) << sequential[i].message();
  }
  std::atomic<int> ok{0}, same{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < 16; ++c) {
    clients.emplace_back([&, c] {
      client::GraspClient own(server_->address());  // each client its own channel
      for (int k = 0; k < 50; ++k) {
        const size_t i = static_cast<size_t>(c + k) % requests.size();
        v1::PlanGraspResponse response;
        client::CallOptions options;
        options.timeout = std::chrono::seconds(120);
        if (!own.PlanGrasp(requests[i], &response, options).ok()) continue;
        ++ok;
        if (google::protobuf::util::MessageDifferencer::Equals(WithoutTiming(response),
                                                               WithoutTiming(sequential[i])))
          ++same;
      }
    });
  }
  for (std::thread& t : clients) t.join();
  EXPECT_EQ(ok.load(), 800);
  EXPECT_EQ(same.load(), 800);
  ExpectHealthy(*client_);
}

// A burst against a graspd with every default (one solve slot per core, the wait queue): 8
// callers × 50 paper-scenario plans at once are all served — none refused, though at most one per
// core is solved at a time — with the answer a lone call gets. Each call waits behind at most 7
// others, far less than the queue's 1 s unless the plans are slow (a sanitizer on a loaded
// machine): a call refused is refused for the queue wait alone, and all 400 must be served
// whenever no served call waited as long as half the queue's 1 s (else the machine, not the
// queue, decided; the counts are printed).
TEST(Graspd, ABurstAgainstTheDefaultsIsServedNotRefused) {
  GraspdProcess server;
  ASSERT_TRUE(server.serving()) << server.log();
  client::GraspClient lone(server.address());
  v1::PlanGraspResponse reference;
  ASSERT_TRUE(lone.PlanGrasp(PaperRequest(), &reference).ok());
  std::atomic<int> ok{0}, same{0}, waited{0}, queue_refused{0};
  std::atomic<std::int64_t> longest_wait_ns{0};
  std::vector<std::string> errors;
  std::mutex errors_mutex;
  std::vector<std::thread> callers;
  for (int c = 0; c < 8; ++c) {
    callers.emplace_back([&] {
      client::GraspClient own(server.address());
      for (int k = 0; k < 50; ++k) {
        v1::PlanGraspResponse response;
        const grpc::Status s = own.PlanGrasp(PaperRequest(), &response);
        if (!s.ok()) {
          if (s.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED &&
              s.error_message().find("--max-queue-wait") != std::string::npos)
            ++queue_refused;
          const std::lock_guard<std::mutex> lock(errors_mutex);
          errors.push_back(s.error_message());
          continue;
        }
        ++ok;
        const auto& q = response.stats().queue_time();
        if (q.seconds() > 0 || q.nanos() > 0) ++waited;
        const std::int64_t wait_ns = q.seconds() * 1000000000LL + q.nanos();
        std::int64_t seen = longest_wait_ns.load();
        while (wait_ns > seen && !longest_wait_ns.compare_exchange_weak(seen, wait_ns)) {
        }
        if (google::protobuf::util::MessageDifferencer::Equals(WithoutTiming(response), WithoutTiming(reference)))
          ++same;
      }
    });
  }
  for (std::thread& t : callers) t.join();
  EXPECT_EQ(ok.load() + queue_refused.load(), 400) << (errors.empty() ? "" : errors.front());
  EXPECT_EQ(same.load(), ok.load());
  const double longest_wait_s = 1e-9 * static_cast<double>(longest_wait_ns.load());
  if (longest_wait_s < 0.5) {
    EXPECT_EQ(ok.load(), 400) << (errors.empty() ? "" : errors.front());
  }
  std::printf("burst of 8 x 50 against the defaults: %d OK, %d of them queued first (longest wait %.3f s), %d "
              "refused for the queue wait\n",
              ok.load(), waited.load(), longest_wait_s, queue_refused.load());
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
}

// A previous answer as the warm start: contacts moved 1 mm, one start suffices.
TEST_F(Service, WarmStartFromThePreviousAnswer) {
  v1::PlanGraspRequest request = PaperRequest();
  v1::PlanGraspResponse previous;
  ASSERT_TRUE(client_->PlanGrasp(request, &previous).ok());
  for (int frame = 0; frame < 5; ++frame) {
    for (v1::Contact& c : *request.mutable_contacts()) c.mutable_position()->set_x(c.position().x() + 0.001);
    v1::WarmStart* warm = request.mutable_options()->mutable_warm_start();
    *warm->mutable_palm_pose() = previous.palm_pose();
    *warm->mutable_joints() = previous.joints();
    v1::PlanGraspResponse response;
    const grpc::Status s = client_->PlanGrasp(request, &response);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(response.status(), v1::PLAN_STATUS_OPTIMAL) << response.message();
    EXPECT_EQ(response.stats().starts(), 1) << response.message();
    ExpectOnContacts(request, response);
    previous = response;
  }
}

// ORIENTATION_MODE_FREE over the wire: more dexterous than FIXED, turned within the bound (the
// angle between the two answers' palm orientations is the reported orientation_change), and a
// stream's frames warm-start from the previous answer's turned palm.
TEST_F(Service, FreeOrientationPlanAndStream) {
  v1::PlanGraspRequest request = PaperRequest();
  v1::PlanGraspResponse fixed, free;
  ASSERT_TRUE(client_->PlanGrasp(request, &fixed).ok());
  request.mutable_options()->set_orientation_mode(v1::ORIENTATION_MODE_FREE);
  request.mutable_options()->set_max_orientation_change(0.3);
  ASSERT_TRUE(client_->PlanGrasp(request, &free).ok());
  ASSERT_EQ(free.status(), v1::PLAN_STATUS_OPTIMAL) << free.message();
  ExpectOnContacts(request, free);
  EXPECT_EQ(fixed.orientation_change(), 0.0);
  EXPECT_GT(free.dexterity(), fixed.dexterity() + 1e-3);
  EXPECT_GT(free.orientation_change(), 0.0);
  EXPECT_LE(free.orientation_change(), 0.3 + 1e-9);
  const auto rotation = [](const v1::Pose& pose) {
    const auto& q = pose.orientation();
    return Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized();
  };
  EXPECT_NEAR(rotation(fixed.palm_pose()).angularDistance(rotation(free.palm_pose())), free.orientation_change(),
              1e-9);

  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto stream = client_->StreamPlanGrasp(&context);
  for (int frame = 0; frame < 5; ++frame) {
    for (v1::Contact& c : *request.mutable_contacts()) c.mutable_position()->set_x(c.position().x() + 0.001);
    ASSERT_TRUE(stream->Write(request));
    v1::PlanGraspResponse answer;
    ASSERT_TRUE(stream->Read(&answer));
    EXPECT_EQ(answer.status(), v1::PLAN_STATUS_OPTIMAL) << answer.message();
    if (frame > 0) {
      EXPECT_EQ(answer.stats().starts(), 1) << answer.message();
    }
    EXPECT_LE(answer.orientation_change(), 0.3 + 1e-9);
    EXPECT_GT(answer.dexterity(), fixed.dexterity() + 1e-3);
    ExpectOnContacts(request, answer);
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
}

// A stream answers every frame it plans, in order, with its index; a bad frame gets its error in
// its answer and the stream goes on.
TEST_F(Service, StreamAnswersInOrderAndABadFrameDoesNotEndIt) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto stream = client_->StreamPlanGrasp(&context);
  v1::PlanGraspRequest bad = PaperRequest();
  bad.mutable_contacts(1)->mutable_position()->set_x(std::nan(""));
  std::vector<v1::PlanGraspResponse> answers;
  for (const v1::PlanGraspRequest& frame : {PaperRequest(), bad, PaperRequest()}) {
    ASSERT_TRUE(stream->Write(frame));
    v1::PlanGraspResponse answer;
    ASSERT_TRUE(stream->Read(&answer));  // one at a time: nothing to skip
    answers.push_back(answer);
  }
  stream->WritesDone();
  v1::PlanGraspResponse extra;
  EXPECT_FALSE(stream->Read(&extra));
  EXPECT_TRUE(stream->Finish().ok());
  ASSERT_EQ(answers.size(), 3u);
  for (uint64_t i = 0; i < 3; ++i) {
    EXPECT_EQ(answers[i].frame(), i);
    EXPECT_EQ(answers[i].skipped_frames(), 0u);
  }
  EXPECT_EQ(answers[0].status(), v1::PLAN_STATUS_OPTIMAL);
  EXPECT_FALSE(answers[0].has_error());
  EXPECT_EQ(answers[1].error().code(), static_cast<int>(StatusCode::INVALID_ARGUMENT));
  EXPECT_NE(answers[1].error().message().find("contacts[1].position.x: not finite"), std::string::npos)
      << answers[1].error().message();
  EXPECT_EQ(answers[2].status(), v1::PLAN_STATUS_OPTIMAL);
  // The third frame was warm-started from the first answer (the bad frame left it in place).
  EXPECT_EQ(answers[2].stats().starts(), 1) << answers[2].message();
  ExpectOnContacts(PaperRequest(), answers[2]);
}

// Frames faster than they are solved: the newest wins and the others are counted as skipped.
TEST_F(Service, StreamNewestFrameWins) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  auto stream = client_->StreamPlanGrasp(&context);
  v1::PlanGraspRequest slow = PaperRequest();
  slow.mutable_options()->set_solver(v1::SOLVER_IPOPT);  // ~0.1 s a frame
  // A budget of its own: frames sent faster than they are answered without one get graspd's
  // paced-stream budget (StreamSentFasterThanAnsweredIsPacedByItsSender).
  slow.mutable_options()->mutable_time_budget()->set_seconds(30);
  constexpr int kFrames = 20;
  for (int i = 0; i < kFrames; ++i) ASSERT_TRUE(stream->Write(slow));
  stream->WritesDone();
  v1::PlanGraspResponse answer;
  std::vector<v1::PlanGraspResponse> answers;
  while (stream->Read(&answer)) answers.push_back(answer);
  EXPECT_TRUE(stream->Finish().ok());
  ASSERT_FALSE(answers.empty());
  uint64_t accounted = 0;
  for (size_t i = 0; i < answers.size(); ++i) {
    if (i > 0) {
      EXPECT_GT(answers[i].frame(), answers[i - 1].frame());
    }
    accounted += 1 + answers[i].skipped_frames();
    EXPECT_EQ(answers[i].status(), v1::PLAN_STATUS_OPTIMAL) << answers[i].message();
  }
  EXPECT_EQ(accounted, static_cast<uint64_t>(kFrames));  // every frame answered or counted as skipped
  EXPECT_LT(answers.size(), static_cast<size_t>(kFrames));
  EXPECT_EQ(answers.back().frame(), static_cast<uint64_t>(kFrames - 1));  // the newest is answered
}

// A stream that sets no time_budget and sends its next frame while one is being planned is paced
// by its sender: the frame being planned stops at graspd's frame budget, and so does every later
// one. Ordered by the metrics, not by sleeps: the second frame is sent once the first is seen
// being solved.
TEST(Graspd, AStreamSentFasterThanAnsweredIsPacedByItsSender) {
  GraspdProcess server({}, /*metrics=*/true);
  ASSERT_TRUE(server.serving()) << server.log();
  const int metrics_port = server.metrics_port();
  auto solving = [&] {
    for (int i = 0; i < 3000; ++i) {
      if (MetricValue(ScrapeMetrics(metrics_port), "graspd_solves_in_flight") == 1) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  };
  client::GraspClient c(server.address());
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60 * kSlowdown));
  auto stream = c.StreamPlanGrasp(&context);
  v1::PlanGraspRequest endless = PaperRequest();
  endless.mutable_options()->set_solver(v1::SOLVER_IPOPT);
  endless.mutable_options()->set_num_starts(1000);  // ~100 s of work; no time_budget
  // The thumb's contact out of reach: no start ever ends on every contact, so the second frame,
  // warm-started from whatever the first had when it stopped, cannot end at once on a converged
  // answer (with reachable contacts it did when the first frame's first start had converged
  // before the second frame came: a race with the scrape that orders them).
  endless.mutable_contacts(0)->mutable_position()->set_z(0.5);
  ASSERT_TRUE(stream->Write(endless));
  ASSERT_TRUE(solving());
  ASSERT_TRUE(stream->Write(endless));  // sent while the first is planned
  stream->WritesDone();
  std::vector<v1::PlanGraspResponse> answers;
  for (v1::PlanGraspResponse a; stream->Read(&a);) answers.push_back(a);
  ASSERT_TRUE(stream->Finish().ok());
  ASSERT_EQ(answers.size(), 2u);
  // The first was planned with no budget until the second came; then it stopped and says why.
  EXPECT_EQ(answers[0].frame(), 0u);
  EXPECT_EQ(answers[0].skipped_frames(), 0u);
  EXPECT_EQ(answers[0].stats().termination(), v1::TERMINATION_CANCELLED) << answers[0].message();
  EXPECT_NE(answers[0].message().find("stopped for the newer frames"), std::string::npos) << answers[0].message();
  EXPECT_NE(answers[0].status(), v1::PLAN_STATUS_OPTIMAL);
  // The second had the paced stream's budget (half the arrival interval, at most 50 ms), not
  // graspd's 5 s cap on a solve without a budget.
  EXPECT_EQ(answers[1].frame(), 1u);
  EXPECT_EQ(answers[1].stats().termination(), v1::TERMINATION_TIME_BUDGET) << answers[1].message();
  EXPECT_EQ(answers[1].message().find("--max-solve-time"), std::string::npos) << answers[1].message();
  EXPECT_LT(answers[1].stats().starts(), 1000) << answers[1].message();
}

// A loopback port that never speaks HTTP/2: a socket that listens and never accepts (the kernel
// completes the TCP handshake, nothing answers). Closed on destruction.
class SilentPort {
 public:
  SilentPort() : fd_(socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in at{};
    at.sin_family = AF_INET;
    at.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t length = sizeof at;
    if (bind(fd_, reinterpret_cast<const sockaddr*>(&at), sizeof at) == 0 && listen(fd_, 8) == 0 &&
        getsockname(fd_, reinterpret_cast<sockaddr*>(&at), &length) == 0)
      address_ = "127.0.0.1:" + std::to_string(ntohs(at.sin_port));
  }
  ~SilentPort() { close(fd_); }
  SilentPort(const SilentPort&) = delete;
  SilentPort& operator=(const SilentPort&) = delete;
  /// "127.0.0.1:PORT"; empty if the socket could not listen.
  [[nodiscard]] const std::string& address() const { return address_; }

 private:
  int fd_;
  std::string address_;
};

// The real recorded MediaPipe frames through graspctl stream, bh3 taking thumb, index and middle
// (the default finger map by name).
struct StreamRun {
  std::vector<v1::PlanGraspResponse> answers;
  std::string summary;
  int exit_code = -1;
  /// The exit code graspctl owes these answers (exit_codes.h): 3 if one is an error, else 4 if one
  /// is not OPTIMAL, else 0.
  int expected_exit_code = 0;
};

// rate_hz 0: lock step (each frame sent once the previous is answered); budget_s 0: none.
StreamRun RunStream(const GraspdProcess& server, double rate_hz, double budget_s, std::vector<std::string> extra = {}) {
  // The stream's deadline (graspctl --timeout, beyond the frames' own duration at `rate_hz`) and
  // the wait for graspctl: generous bounds that only a stuck stream reaches.
  std::vector<std::string> args = {GRASPCTL_PATH, "--server", server.address(), "--timeout", "240", "stream",
                                   std::string(GRASP_SHARED_DIR) + "/data/mediapipe/asl_hand_3d.full.json",
                                   "--rate", std::to_string(rate_hz)};
  if (budget_s > 0.0) {
    args.push_back("--frame-budget");
    args.push_back(std::to_string(budget_s));
  }
  args.insert(args.end(), extra.begin(), extra.end());
  const CommandResult r = RunCommand(args, "", std::chrono::seconds(300));
  StreamRun run;
  run.exit_code = r.exit_code;
  std::istringstream lines(r.out);
  for (std::string line; std::getline(lines, line);) {
    const size_t at = line.find("\"answer\":");
    if (at == std::string::npos || line.back() != '}') continue;
    v1::PlanGraspResponse answer;
    const std::string json = line.substr(at + 9, line.size() - at - 10);
    EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, &answer).ok()) << line;
    // The frame counters are JSON numbers, not strings (proto3 JSON quotes 64-bit integers).
    if (answer.frame() > 0) {
      EXPECT_NE(json.find("\"frame\":" + std::to_string(answer.frame())), std::string::npos) << json;
    }
    if (answer.skipped_frames() > 0) {
      EXPECT_NE(json.find("\"skipped_frames\":" + std::to_string(answer.skipped_frames())), std::string::npos) << json;
    }
    if (answer.has_error()) {
      run.expected_exit_code = 3;
    } else if (answer.status() != v1::PLAN_STATUS_OPTIMAL && run.expected_exit_code == 0) {
      run.expected_exit_code = 4;
    }
    run.answers.push_back(answer);
  }
  std::istringstream err_lines(r.err);  // the summary: stderr's last line, one JSON object
  for (std::string line; std::getline(err_lines, line);) run.summary = line;
  graspplan::tools::v1::StreamSummary summary;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(run.summary, &summary).ok()) << run.summary;
  return run;
}

// What every answer of a stream of the recorded frames must be, whatever the machine's speed, counted.
struct StreamCounts {
  uint64_t accounted = 0;
  int optimal = 0, unreachable = 0, limits_violated = 0, cut_short = 0;
};
StreamCounts CheckStreamAnswers(const StreamRun& run) {
  StreamCounts n;
  EXPECT_FALSE(run.answers.empty());
  for (size_t i = 0; i < run.answers.size(); ++i) {
    const v1::PlanGraspResponse& a = run.answers[i];
    if (i > 0) {
      EXPECT_GT(a.frame(), run.answers[i - 1].frame());
    }
    n.accounted += 1 + a.skipped_frames();
    EXPECT_FALSE(a.has_error()) << a.error().message();
    // A frame its budget cut short says so: FEASIBLE or INCOMPLETE, never a statement about the
    // problem (UNREACHABLE, LIMITS_VIOLATED) nor OPTIMAL.
    const v1::Termination t = a.stats().termination();
    EXPECT_NE(t, v1::TERMINATION_UNSPECIFIED) << "frame " << a.frame();
    if (t == v1::TERMINATION_TIME_BUDGET || t == v1::TERMINATION_CANCELLED) {
      ++n.cut_short;
      EXPECT_TRUE(a.status() == v1::PLAN_STATUS_FEASIBLE || a.status() == v1::PLAN_STATUS_INCOMPLETE)
          << "frame " << a.frame() << ": " << a.message();
    } else {
      EXPECT_NE(a.status(), v1::PLAN_STATUS_INCOMPLETE) << "frame " << a.frame() << ": " << a.message();
    }
    if (a.status() == v1::PLAN_STATUS_OPTIMAL) {
      EXPECT_EQ(t, v1::TERMINATION_CONVERGED) << "frame " << a.frame();
      ++n.optimal;
      EXPECT_EQ(a.fingers_size(), 3);
      for (const v1::FingerResult& f : a.fingers()) {
        EXPECT_TRUE(f.reached());
        EXPECT_LE(f.residual(), 1e-6) << "frame " << a.frame() << " " << f.name();
      }
      for (const v1::JointState& j : a.joints()) {
        EXPECT_GE(j.position(), j.lower()) << "frame " << a.frame() << " " << j.name();
        EXPECT_LE(j.position(), j.upper()) << "frame " << a.frame() << " " << j.name();
      }
    } else if (a.status() == v1::PLAN_STATUS_UNREACHABLE) {
      ++n.unreachable;
      bool named = false;
      for (const v1::FingerResult& f : a.fingers())
        if (!f.reached()) named = named || a.message().find(" " + f.name() + " by ") != std::string::npos;
      EXPECT_TRUE(named) << a.message();
    } else if (a.status() == v1::PLAN_STATUS_LIMITS_VIOLATED) {
      ++n.limits_violated;
    }
  }
  return n;
}

// A template for lock-step runs whose every answer the code alone decides: the fast path with 4
// starts (no Ipopt fallback, no time budget), so a frame's answer is the same on any machine.
std::string LockStepTemplate() {
  static const std::string file = [] {
    const std::string path = MakeTempDir() + "/lock_step.template.json";
    WriteFile(path, R"({"hand": {"hand_id": "bh3"}, "options": {"solver": "SOLVER_INTERIOR_POINT", "num_starts": 4}})");
    return path;
  }();
  return file;
}

// Lock-step frames under a sanitizer take ~40 times as long (the hard ones ~0.2 s): there, the
// file's first 80 frames only (mostly hard ones).
constexpr int kLockStepFrames = kSanitized ? 80 : 325;
std::vector<std::string> LockStepArgs() {
  return {"--template", LockStepTemplate(), "--first", std::to_string(kLockStepFrames)};
}

// The recorded frames in lock step: each answered, in order, none skipped, none cut short (a
// lock-step stream gets no budget from graspd), the OPTIMAL ones exact on their contacts.
TEST_F(Service, StreamRecordedMediaPipeFramesInLockStep) {
  const StreamRun run = RunStream(*server_, 0.0, 0.0, LockStepArgs());
  ASSERT_EQ(run.exit_code, run.expected_exit_code) << run.summary;
  std::cout << "asl_hand_3d.full.json through bh3 in lock step: " << run.summary << "\n";
  const StreamCounts n = CheckStreamAnswers(run);
  ASSERT_EQ(run.answers.size(), static_cast<size_t>(kLockStepFrames));
  for (size_t i = 0; i < run.answers.size(); ++i) {
    EXPECT_EQ(run.answers[i].frame(), i);
    EXPECT_EQ(run.answers[i].skipped_frames(), 0u);
  }
  EXPECT_EQ(n.cut_short, 0);
  // When this was written (Release build): of 325, 223 OPTIMAL and 102 LIMITS_VIOLATED (hand shapes
  // BH-3 cannot take within its ±20° lateral and ±80° flexion ranges); of the first 80, 21 and 59.
  // A little slack for another compiler's rounding (the sanitizer builds are Clang's).
  EXPECT_GE(n.optimal, kSanitized ? 15 : 200);
  EXPECT_EQ(n.optimal + n.limits_violated + n.unreachable, kLockStepFrames);
  // The summary line (graspplan.tools.v1.StreamSummary) counts what the answers say.
  const auto summary = ParseJson<graspplan::tools::v1::StreamSummary>(run.summary.substr(run.summary.find('{')));
  EXPECT_EQ(summary.frames(), static_cast<uint32_t>(kLockStepFrames));
  EXPECT_EQ(summary.answered(), static_cast<uint32_t>(kLockStepFrames));
  EXPECT_EQ(summary.skipped(), 0u);
  const auto outcome = [&](const std::string& name) {
    return summary.outcomes().count(name) ? static_cast<int>(summary.outcomes().at(name)) : 0;
  };
  EXPECT_EQ(outcome("PLAN_STATUS_OPTIMAL"), n.optimal);
  EXPECT_EQ(outcome("PLAN_STATUS_LIMITS_VIOLATED"), n.limits_violated);
  EXPECT_EQ(outcome("PLAN_STATUS_UNREACHABLE"), n.unreachable);
  EXPECT_NEAR(summary.optimal_percent(), 100.0 * n.optimal / kLockStepFrames, 1e-3);
}

// At 100 Hz (as much slower as a sanitizer build is) with an 8 ms frame budget (scaled alike). How
// many frames are answered within it depends on the machine's speed: printed (the README quotes
// it), not asserted; every answer must still be what CheckStreamAnswers says, and the newest frame
// is always answered.
TEST_F(Service, StreamRecordedMediaPipeFramesAt100Hz) {
  const StreamRun run = RunStream(*server_, 100.0 / kSlowdown, 0.008 * kSlowdown);
  ASSERT_EQ(run.exit_code, run.expected_exit_code) << run.summary;  // never a stream error
  std::cout << "asl_hand_3d.full.json through bh3 at 100 Hz: " << run.summary << "\n";  // quoted in the README
  const StreamCounts n = CheckStreamAnswers(run);
  EXPECT_EQ(n.accounted, 325u);  // every frame answered or counted as skipped
  ASSERT_FALSE(run.answers.empty());
  EXPECT_EQ(run.answers.back().frame(), 324u);
  std::cout << "  answered " << run.answers.size() << ", OPTIMAL " << n.optimal << ", UNREACHABLE " << n.unreachable
            << ", cut short by the frame budget " << n.cut_short << "\n";
}

// The same frames with no options at all (bare landmarks, no frame budget), at 100 Hz: graspd
// paces the stream by its sender, so the hard frames (their full search runs 64 starts and the
// Ipopt fallback, up to ~0.5 s) are cut short and say so instead of holding the stream while newer
// frames are dropped. The figures (answered, latency) are printed for the README.
TEST_F(Service, StreamWithoutOptionsGetsTheFrameBudget) {
  const StreamRun run = RunStream(*server_, 100.0 / kSlowdown, 0.0);
  ASSERT_EQ(run.exit_code, run.expected_exit_code) << run.summary;
  std::cout << "asl_hand_3d.full.json through bh3 at 100 Hz, no options: " << run.summary << "\n";  // README
  const StreamCounts n = CheckStreamAnswers(run);
  EXPECT_EQ(n.accounted, 325u);
  ASSERT_FALSE(run.answers.empty());
  EXPECT_EQ(run.answers.back().frame(), 324u);
  // A budget was applied: with none, no search of these frames is cut short (the lock-step test).
  EXPECT_GT(n.cut_short, 0);
  for (const v1::PlanGraspResponse& a : run.answers)
    if (a.stats().termination() == v1::TERMINATION_CANCELLED) {
      EXPECT_NE(a.message().find("stopped for the newer frames"), std::string::npos) << a.message();
    }
  std::cout << "  answered " << run.answers.size() << ", OPTIMAL " << n.optimal << ", cut short by the frame budget "
            << n.cut_short << "\n";
}

// graspctl stream --timeout is the longest wait for the call to start and for each answer owed.
// Against a port that never speaks HTTP/2 (a socket that listens and never accepts) the call never
// starts: it is cancelled after --timeout (not gRPC's 20 s connection timeout), exit 5 (no answer),
// the summary still the last line of stderr. (An answer owed and late: graspctl_stream_stdin.)
TEST(Graspd, GraspctlStreamEndsWhenAnAnswerIsOverdue) {
  const SilentPort silent;
  ASSERT_FALSE(silent.address().empty());
  for (const char* rate : {"0", "100"}) {
    const CommandResult r = RunCommand({GRASPCTL_PATH, "--server", silent.address(), "--timeout", "0.3", "stream",
                                        std::string(GRASP_SHARED_DIR) + "/data/mediapipe/asl_hand_3d.full.json",
                                        "--rate", rate},
                                       "", std::chrono::seconds(120));
    EXPECT_EQ(r.exit_code, 5) << rate << ": " << r.err;
    EXPECT_NE(r.err.find("DEADLINE_EXCEEDED): stream: no answer within --timeout 0.3 s"), std::string::npos) << r.err;
    std::string last;
    std::istringstream lines(r.err);
    for (std::string line; std::getline(lines, line);) last = line;
    graspplan::tools::v1::StreamSummary summary;
    EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(last, &summary).ok()) << last;
    EXPECT_EQ(summary.frames(), 0u) << last;  // the call never started: no frame was sent
    EXPECT_EQ(summary.answered(), 0u) << last;
  }
}

// A joint-step bound, in lock step (the answers decided by the code alone, as above): every answer
// within the bound of the one before, OPTIMAL or not.
TEST_F(Service, StreamWithAJointStepBoundIsContinuous) {
  constexpr double kStep = 0.3;
  std::vector<std::string> args = LockStepArgs();
  args.insert(args.end(), {"--max-joint-step", std::to_string(kStep)});
  const StreamRun run = RunStream(*server_, 0.0, 0.0, args);
  ASSERT_EQ(run.exit_code, run.expected_exit_code) << run.summary;
  std::cout << "with --max-joint-step " << kStep << ": " << run.summary << "\n";
  ASSERT_EQ(run.answers.size(), static_cast<size_t>(kLockStepFrames));
  int pairs = 0, optimal_pairs = 0;
  const auto on_contacts = [](const v1::PlanGraspResponse& r) {
    if (r.fingers().empty()) return false;
    for (const v1::FingerResult& f : r.fingers())
      if (!f.reached()) return false;
    return true;
  };
  for (size_t i = 1; i < run.answers.size(); ++i) {
    const v1::PlanGraspResponse& a = run.answers[i - 1];
    const v1::PlanGraspResponse& b = run.answers[i];
    ASSERT_FALSE(a.has_error() || b.has_error()) << a.error().message() << b.error().message();
    // Every answer is bounded by the one before it (the stream's warm start), OPTIMAL or not.
    ASSERT_EQ(a.joints_size(), b.joints_size());
    for (int j = 0; j < a.joints_size(); ++j)
      EXPECT_LE(std::abs(b.joints(j).position() - a.joints(j).position()), kStep + 1e-6)
          << "frames " << a.frame() << " -> " << b.frame() << " " << b.joints(j).name();
    pairs += on_contacts(a) && on_contacts(b);
    optimal_pairs += a.status() == v1::PLAN_STATUS_OPTIMAL && b.status() == v1::PLAN_STATUS_OPTIMAL;
  }
  // Not vacuous: many pairs had every fingertip on its moving contact (so the joints had to move).
  // When this was written: 298 of 324 pairs, 179 both OPTIMAL; of the first 80 frames' 79, 70 and 6.
  std::cout << "pairs on the contacts: " << pairs << ", both OPTIMAL: " << optimal_pairs << "\n";
  EXPECT_GE(pairs, kSanitized ? 55 : 250);
  EXPECT_GE(optimal_pairs, kSanitized ? 3 : 150);
}

// ---- graspctl ----

CommandResult Graspctl(const GraspdProcess& server, std::vector<std::string> args,
                       const std::string& input = "") {
  args.insert(args.begin(), {GRASPCTL_PATH, "--server", server.address()});
  return RunCommand(args, input);
}

TEST_F(Service, GraspctlPlanEvaluateHandsHealth) {
  const CommandResult plan = Graspctl(*server_, {"plan", kPaperFile});
  ASSERT_EQ(plan.exit_code, 0) << plan.err;
  const auto answer = ParseJson<v1::PlanGraspResponse>(plan.out);
  EXPECT_EQ(answer.status(), v1::PLAN_STATUS_OPTIMAL);
  ExpectOnContacts(PaperRequest(), answer);
  v1::PlanGraspResponse direct;
  ASSERT_TRUE(client_->PlanGrasp(PaperRequest(), &direct).ok());
  EXPECT_TRUE(
      google::protobuf::util::MessageDifferencer::Equals(WithoutTiming(answer), WithoutTiming(direct)));

  // Standard input works too, and evaluate gives back the plan's DXT.
  const CommandResult evaluate = Graspctl(*server_, {"evaluate", "-"}, ToJson(EvaluateAnswer(answer)));
  ASSERT_EQ(evaluate.exit_code, 0) << evaluate.err;
  EXPECT_EQ(ParseJson<v1::EvaluateDexterityResponse>(evaluate.out).dexterity(), answer.dexterity());

  const CommandResult hands = Graspctl(*server_, {"hands"});
  ASSERT_EQ(hands.exit_code, 0) << hands.err;
  EXPECT_EQ(ParseJson<v1::ListHandsResponse>(hands.out).hands(0).id(), "bh3");

  const CommandResult health = Graspctl(*server_, {"health"});
  EXPECT_EQ(health.exit_code, 0) << health.err;
  EXPECT_NE(health.out.find("SERVING"), std::string::npos);
}

// The paper's experiment on the BH-3 its printed numbers fix (built-in "bh3-paper"), from the
// shipped request file: the start angles and DXT₀ the paper prints, and a DXT* at least as high.
TEST_F(Service, PaperBh3RequestReproducesThePapersStart) {
  const std::string file = std::string(GRASP_TEST_DATA_DIR) + "/paper_bh3.request.json";
  const CommandResult plan = Graspctl(*server_, {"plan", file});
  ASSERT_EQ(plan.exit_code, 0) << plan.err;
  const auto answer = ParseJson<v1::PlanGraspResponse>(plan.out);
  v1::PlanGraspRequest request;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(ReadFile(file), &request).ok());
  EXPECT_EQ(answer.status(), v1::PLAN_STATUS_OPTIMAL) << answer.message();
  ExpectOnContacts(request, answer, testing::Bh3PaperReference());
  // Eq. (6) puts the palm at the printed O_R⁰ = (47.5, −28, −16.04) mm.
  const auto& start = answer.initial_palm_pose().position();
  EXPECT_NEAR(start.x(), 0.0475, 1e-9);
  EXPECT_NEAR(start.y(), -0.028, 1e-9);
  EXPECT_NEAR(start.z(), -0.01604, 1e-9);
  const std::map<std::string, double> printed_start = {
      {"thumb_lateral", 0.0},     {"thumb_flex1", -18.15},  {"thumb_flex2", -81.92},
      {"index_lateral", -7.26},   {"index_flex1", -112.62}, {"index_flex2", 104.01},
      {"middle_lateral", 7.26},   {"middle_flex1", -112.62}, {"middle_flex2", 104.01}};
  ASSERT_EQ(answer.initial_joints_size(), 9);
  for (const v1::JointState& j : answer.initial_joints()) {
    ASSERT_EQ(printed_start.count(j.name()), 1u) << j.name();
    EXPECT_NEAR(j.position() * 180.0 / M_PI, printed_start.at(j.name()), 0.05) << j.name();
  }
  EXPECT_NEAR(answer.initial_dexterity(), 0.06142, 1e-3);
  EXPECT_GE(answer.dexterity(), 0.75062);
  for (const v1::JointState& j : answer.joints()) {  // DXT > 1/3: every flexion within the physical ±80°
    if (j.name().find("flex") != std::string::npos) {
      EXPECT_LT(std::abs(j.position()), 80.0 * M_PI / 180.0) << j.name();
    }
  }
}

// Every row of the exit-code table (exit_codes.h; client/README.md and server/README.md show it),
// for graspctl here and for graspd and graspbench in Graspd.ExitCodesOfGraspdAndGraspbench.
TEST_F(Service, GraspctlExitCodes) {
  // 2: usage or input.
  EXPECT_EQ(Graspctl(*server_, {}).exit_code, 2);        // no subcommand
  EXPECT_EQ(Graspctl(*server_, {"plan"}).exit_code, 2);  // no file
  EXPECT_EQ(Graspctl(*server_, {"--bogus", "health"}).exit_code, 2);
  EXPECT_EQ(Graspctl(*server_, {"plan", "/nonexistent.json"}).exit_code, 2);
  EXPECT_EQ(Graspctl(*server_, {"plan", "-"}, "{not json").exit_code, 2);
  EXPECT_EQ(RunCommand({GRASPCTL_PATH, "--help"}).exit_code, 0);
  const CommandResult version = RunCommand({GRASPCTL_PATH, "--version"});
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_EQ(version.out, "graspctl " GRASPPLAN_VERSION "\n");

  // 0: answered as asked.
  EXPECT_EQ(Graspctl(*server_, {"plan", kPaperFile}).exit_code, 0);
  EXPECT_EQ(Graspctl(*server_, {"health"}).exit_code, 0);
  EXPECT_EQ(Graspctl(*server_, {"hands"}).exit_code, 0);

  // 3: the server answered an error: code and message on stderr.
  v1::PlanGraspRequest bad = PaperRequest();
  bad.mutable_contacts(0)->set_finger("ring");
  const CommandResult rpc = Graspctl(*server_, {"plan", "-"}, ToJson(bad));
  EXPECT_EQ(rpc.exit_code, 3);
  EXPECT_NE(rpc.err.find("INVALID_ARGUMENT"), std::string::npos) << rpc.err;
  EXPECT_NE(rpc.err.find("contacts[0].finger"), std::string::npos) << rpc.err;

  // 5: no answer — no server there, or a port that never speaks HTTP/2 (a listening socket nobody
  // accepts on), or the deadline.
  const CommandResult down = RunCommand({GRASPCTL_PATH, "--server", "127.0.0.1:1", "--timeout", "2", "health"});
  EXPECT_EQ(down.exit_code, 5) << down.err;
  EXPECT_NE(down.err.find("UNAVAILABLE"), std::string::npos) << down.err;
  const SilentPort silent;
  ASSERT_FALSE(silent.address().empty());
  for (const std::vector<std::string>& command :
       {std::vector<std::string>{"plan", kPaperFile}, std::vector<std::string>{"hands"}}) {
    std::vector<std::string> argv = {GRASPCTL_PATH, "--server", silent.address(), "--timeout", "1"};
    argv.insert(argv.end(), command.begin(), command.end());
    const CommandResult r = RunCommand(argv);
    EXPECT_EQ(r.exit_code, 5) << command[0] << ": " << r.err;
  }

  // 4: answered, not OPTIMAL: the response is printed, the exit code says so.
  v1::PlanGraspRequest far = PaperRequest();
  far.mutable_contacts(0)->mutable_position()->set_y(-1.0);
  // A budget of its own, so that graspd's --max-solve-time cap (5 s) does not cut the search short
  // where the machine is slow (a sanitizer build): cut short, the answer would be INCOMPLETE.
  far.mutable_options()->mutable_time_budget()->set_seconds(60);
  const CommandResult unreachable = Graspctl(*server_, {"--timeout", "120", "plan", "-"}, ToJson(far));
  EXPECT_EQ(unreachable.exit_code, 4) << unreachable.err;
  const auto answer = ParseJson<v1::PlanGraspResponse>(unreachable.out);
  EXPECT_EQ(answer.status(), v1::PLAN_STATUS_UNREACHABLE) << answer.message();
  EXPECT_NE(answer.stats().termination(), v1::TERMINATION_TIME_BUDGET) << answer.message();

  // A stream exits as a plan would for its frames: 0 when every answer is OPTIMAL, 4 when one is
  // not, 3 when one is an error (an unknown hand, the wrong handedness), 5 with no server.
  const std::string frames = std::string(GRASP_SHARED_DIR) + "/data/mediapipe/asl_hand_3d.full.json";
  const auto stream = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = {"--timeout", "60", "stream", frames, "--first", "3"};
    args.insert(args.end(), extra.begin(), extra.end());
    return Graspctl(*server_, args);
  };
  const CommandResult optimal = stream({"--hand", "bh3", "--frame-budget", "30"});
  EXPECT_EQ(optimal.exit_code, 0) << optimal.err;
  const CommandResult cut_short = stream({"--hand", "bh3", "--frame-budget", "0.000001"});
  EXPECT_EQ(cut_short.exit_code, 4) << cut_short.err;
  EXPECT_NE(cut_short.err.find("PLAN_STATUS_INCOMPLETE"), std::string::npos) << cut_short.err;
  // Lock step (--rate 0): every frame is answered, none superseded by the next (at --rate 100 a
  // loaded machine answered the first error after all three had arrived: "1 of 1").
  const CommandResult unknown_hand = stream({"--hand", "no-such-hand", "--rate", "0"});
  EXPECT_EQ(unknown_hand.exit_code, 3) << unknown_hand.err;
  EXPECT_NE(unknown_hand.err.find("3 of 3 answers are errors"), std::string::npos) << unknown_hand.err;
  const CommandResult wrong_side = stream({"--hand", "bh3", "--handedness", "left"});
  EXPECT_EQ(wrong_side.exit_code, 3) << wrong_side.err;
  EXPECT_NE(wrong_side.err.find("INVALID_ARGUMENT"), std::string::npos) << wrong_side.err;
  const CommandResult no_server =
      RunCommand({GRASPCTL_PATH, "--server", "127.0.0.1:1", "--timeout", "2", "stream", frames, "--hand", "bh3", "--first", "2"});
  EXPECT_EQ(no_server.exit_code, 5) << no_server.err;
}

// The load generator runs against a real server and reports what it saw (figures come from the
// README's command, not from this short run).
TEST_F(Service, GraspbenchSmoke) {
  const CommandResult r =
      RunCommand({GRASPBENCH_PATH, "--server", server_->address(), "--request", kPaperFile, "--concurrency",
                  "2", "--duration", "1", "--max-requests", "50", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  // One graspplan.tools.v1.BenchSummary, every field known to the schema.
  const auto summary = ParseJson<graspplan::tools::v1::BenchSummary>(r.out);
  EXPECT_EQ(summary.mode(), "closed");
  EXPECT_EQ(summary.concurrency(), 2u);
  EXPECT_GT(summary.ok(), 0u);  // some requests were answered
  EXPECT_LE(summary.ok(), 50u);
  EXPECT_EQ(summary.errors(), 0u);
  EXPECT_EQ(summary.not_optimal(), 0u);
  EXPECT_TRUE(summary.error_codes().empty());
  EXPECT_FALSE(summary.has_rate());  // an open-loop field
  ASSERT_EQ(summary.status_codes().count("OK"), 1u) << r.out;
  EXPECT_EQ(summary.status_codes().at("OK"), summary.ok());
  ASSERT_EQ(summary.latency_ms().count("OK"), 1u) << r.out;
  const auto& ok = summary.latency_ms().at("OK");
  EXPECT_GT(summary.p50_ms(), 0.0);
  EXPECT_EQ(ok.p99(), summary.p99_ms());
  EXPECT_LE(summary.p50_ms(), summary.p90_ms());
  EXPECT_LE(summary.p90_ms(), summary.p99_ms());
  EXPECT_LE(summary.p99_ms(), summary.max_ms());
  // Zeros are printed, not left out.
  EXPECT_NE(r.out.find("\"errors\":0"), std::string::npos) << r.out;
}

// ---- servers of their own ----

// The flags (whole words "--name" in a text).
std::set<std::string> FlagsIn(const std::string& text) {
  std::set<std::string> flags;
  for (size_t at = text.find("--"); at != std::string::npos; at = text.find("--", at + 2)) {
    if (at > 0 && (std::isalnum(static_cast<unsigned char>(text[at - 1])) || text[at - 1] == '-')) continue;
    size_t end = at + 2;
    while (end < text.size() && (std::islower(static_cast<unsigned char>(text[end])) ||
                                 std::isdigit(static_cast<unsigned char>(text[end])) || text[end] == '-'))
      ++end;
    if (end > at + 2 && std::islower(static_cast<unsigned char>(text[at + 2]))) flags.insert(text.substr(at, end - at));
  }
  return flags;
}

// --help lists every flag this test knows graspd has, and server/README documents every flag
// --help lists (a flag added without its documentation fails here).
TEST(Graspd, HelpDocumentsEveryFlag) {
  const CommandResult help = RunCommand({GRASPD_PATH, "--help"});
  EXPECT_EQ(help.exit_code, 0);
  const std::set<std::string> in_help = FlagsIn(help.out);
  for (const char* flag : {"--listen", "--hands-dir", "--max-concurrent-solves", "--max-queued", "--max-queue-wait", "--log-level",
                           "--log-format", "--shutdown-grace", "--max-message-bytes", "--port-file",
                           "--tls-cert", "--tls-key", "--tls-client-ca", "--auth-tokens", "--max-streams",
                           "--max-threads", "--max-contacts", "--max-fingers", "--max-joints",
                           "--max-urdf-bytes", "--max-starts", "--max-time-budget", "--inline-hand-cache",
                           "--keepalive-time", "--keepalive-timeout", "--min-ping-interval",
                           "--max-ping-strikes", "--max-connection-idle", "--max-connection-age",
                           "--max-connections", "--max-connections-per-peer", "--max-streams-per-connection",
                           "--max-memory", "--max-solve-time", "--metrics-listen", "--metrics-port-file",
                           "--version", "--help"})
    EXPECT_EQ(in_help.count(flag), 1u) << flag << " is not in --help";
  const std::set<std::string> in_readme = FlagsIn(ReadFile(std::string(GRASP_SOURCE_DIR) + "/server/README.md"));
  for (const std::string& flag : in_help) EXPECT_EQ(in_readme.count(flag), 1u) << flag << " is not in server/README.md";
}

// Without a queue (--max-queued 0), a call that finds the one slot busy is refused at once.
TEST(Graspd, WithoutAQueueACallBeyondTheSlotsIsRefused) {
  GraspdProcess server({"--max-concurrent-solves", "1", "--max-queued", "0"});
  ASSERT_TRUE(server.serving()) << server.log();
  std::atomic<int> ok{0}, exhausted{0}, other{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < 6; ++i) {
    threads.emplace_back([&] {
      client::GraspClient c(server.address());
      v1::PlanGraspRequest request = PaperRequest();
      request.mutable_options()->set_solver(v1::SOLVER_IPOPT);  // ~0.1 s each: the six overlap
      v1::PlanGraspResponse response;
      const grpc::Status s = c.PlanGrasp(request, &response);
      if (s.ok()) {
        ++ok;
      } else if (s.error_code() == StatusCode::RESOURCE_EXHAUSTED &&
                 s.error_message().find("--max-queued") != std::string::npos) {
        ++exhausted;
      } else {
        ++other;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_GE(ok.load(), 1);
  EXPECT_GE(exhausted.load(), 1);
  EXPECT_EQ(other.load(), 0);
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
}

// Holds graspd's one solve slot with an Ipopt plan of 1,000 starts and a 60 s budget (answered OK
// only if nothing stops it) until destroyed (then cancelled); held() once graspd's metrics show it
// solving.
class SlotHolder {
 public:
  explicit SlotHolder(const GraspdProcess& server)
      : stub_(v1::GraspPlannerService::NewStub(
            grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()))) {
    v1::PlanGraspRequest endless = PaperRequest();
    endless.mutable_options()->set_solver(v1::SOLVER_IPOPT);
    endless.mutable_options()->set_num_starts(1000);
    endless.mutable_options()->mutable_time_budget()->set_seconds(60);
    thread_ = std::thread([this, endless] {
      v1::PlanGraspResponse r;
      (void)stub_->PlanGrasp(&context_, endless, &r);
    });
    held_ = AwaitMetric(server.metrics_port(), "graspd_solves_in_flight", 1,
                        std::chrono::seconds(60 * testing::kSlowdown));
  }
  ~SlotHolder() { Release(); }
  SlotHolder(const SlotHolder&) = delete;
  SlotHolder& operator=(const SlotHolder&) = delete;
  [[nodiscard]] bool held() const { return held_; }
  void Release() {
    context_.TryCancel();
    if (thread_.joinable()) thread_.join();
  }

 private:
  std::unique_ptr<v1::GraspPlannerService::Stub> stub_;
  grpc::ClientContext context_;
  std::thread thread_;
  bool held_ = false;
};

// EvaluateDexterity takes a solve slot as PlanGrasp does (its hull and IK are work): with the one
// slot held by a plan (seen in the metrics) and no queue, it is refused naming --max-queued; once
// the slot is free it is answered.
TEST(Graspd, EvaluateDexterityTakesASolveSlot) {
  GraspdProcess server({"--max-concurrent-solves", "1", "--max-queued", "0"}, /*metrics=*/true);
  ASSERT_TRUE(server.serving()) << server.log();
  SlotHolder holder(server);
  ASSERT_TRUE(holder.held());
  client::GraspClient c(server.address());
  v1::PlanGraspResponse plan;
  ASSERT_FALSE(c.PlanGrasp(PaperRequest(), &plan).ok());  // the slot is taken
  v1::EvaluateDexterityResponse evaluated;
  v1::EvaluateDexterityRequest request;
  request.mutable_hand()->set_hand_id("bh3");
  for (const char* f : {"thumb", "index", "middle"})
    for (const char* j : {"_lateral", "_flex1", "_flex2"}) {
      v1::JointState* state = request.add_joints();
      state->set_name(std::string(f) + j);
      state->set_position(0.1);
    }
  const grpc::Status refused = c.EvaluateDexterity(request, &evaluated);
  EXPECT_EQ(refused.error_code(), StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("--max-queued"), std::string::npos) << refused.error_message();
  holder.Release();
  grpc::Status answered;
  for (const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(60 * testing::kSlowdown);
       std::chrono::steady_clock::now() < end;) {  // the slot frees once the cancelled solve stops
    answered = c.EvaluateDexterity(request, &evaluated);
    if (answered.ok()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(answered.ok()) << answered.error_message();
  EXPECT_NEAR(evaluated.dexterity(), 1.0 - 0.1 / (20.0 * M_PI / 180.0), 1e-12);  // a lateral joint, by Def. 1
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
}

// The wait queue, step by step, each step decided by what graspd reports (its gauges), not by a
// clock: one slot held by a call that runs until cancelled; calls behind it wait, first come first
// served, behind at most --max-queued others and for at most --max-queue-wait; a deadline or the
// caller leaving ends a wait; a queued call is served once the slot frees and says how long it waited.
TEST(Graspd, CallsQueueForASlotWithinItsBounds) {
  GraspdProcess server({"--max-concurrent-solves", "1", "--max-queued", "3", "--max-queue-wait", "30"},
                       /*metrics=*/true);
  ASSERT_TRUE(server.serving()) << server.log();
  const int metrics_port = server.metrics_port();
  auto gauge = [&](const char* name) { return MetricValue(ScrapeMetrics(metrics_port), name); };
  // Polls (bounded) until the gauge reads `value`.
  auto await = [&](const char* name, double value) {
    for (int i = 0; i < 3000; ++i) {
      if (gauge(name) == value) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  };
  auto stub =
      v1::GraspPlannerService::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  v1::PlanGraspRequest endless = PaperRequest();
  endless.mutable_options()->set_solver(v1::SOLVER_IPOPT);
  endless.mutable_options()->set_num_starts(1000);  // ~100 s of work if nothing stops it
  endless.mutable_options()->mutable_time_budget()->set_seconds(60);

  // The slot's holder.
  grpc::ClientContext holder_context;
  grpc::Status holder_status;
  std::thread holder([&] {
    v1::PlanGraspResponse r;
    holder_status = stub->PlanGrasp(&holder_context, endless, &r);
  });
  ASSERT_TRUE(await("graspd_solves_in_flight", 1));

  // Three quick plans queue behind it, in a known order (each seen queued before the next is sent).
  std::vector<int> served;  // the three, as they were answered
  std::mutex served_mutex;
  std::vector<v1::PlanGraspResponse> answers(3);
  std::vector<grpc::Status> statuses(3);
  std::vector<std::thread> queued;
  for (int i = 0; i < 3; ++i) {
    queued.emplace_back([&, i] {
      grpc::ClientContext context;
      statuses[i] = stub->PlanGrasp(&context, PaperRequest(), &answers[i]);
      const std::lock_guard<std::mutex> lock(served_mutex);
      served.push_back(i);
    });
    ASSERT_TRUE(await("graspd_solves_queued", i + 1));
  }
  // The queue is full: one more is refused at once, naming the flag, before it is even validated.
  {
    client::GraspClient c(server.address());
    v1::PlanGraspRequest invalid = PaperRequest();
    invalid.mutable_options()->set_num_starts(-1);
    v1::PlanGraspResponse r;
    const grpc::Status s = c.PlanGrasp(invalid, &r);
    EXPECT_EQ(s.error_code(), StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_NE(s.error_message().find("--max-queued"), std::string::npos) << s.error_message();
  }
  EXPECT_EQ(gauge("graspd_solves_queued"), 3);

  // The holder leaves: the three are served one at a time.
  holder_context.TryCancel();
  holder.join();
  for (std::thread& t : queued) t.join();
  EXPECT_EQ(holder_status.error_code(), StatusCode::CANCELLED);
  // All three served. (Their order of arrival at the client is not their order of admission — a
  // slot frees before its answer is on the wire — so first come, first served is checked where the
  // admission order itself is seen: SolveQueue.AdmitsAtMostItsSlotsAndServesEveryWaiterInArrivalOrder.)
  EXPECT_EQ(served.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(statuses[i].ok()) << statuses[i].error_message();
    EXPECT_EQ(answers[i].status(), v1::PLAN_STATUS_OPTIMAL);
    // Each waited at least from being seen queued to the holder's cancellation.
    const auto& q = answers[i].stats().queue_time();
    EXPECT_GT(q.seconds() * 1000000000LL + q.nanos(), 0) << i;
  }
  EXPECT_EQ(gauge("graspd_solves_queued"), 0);
  EXPECT_GE(MetricValue(ScrapeMetrics(metrics_port), "graspd_queue_wait_seconds_count"), 3);

  // A queued call whose caller leaves, and one whose deadline passes, leave the queue.
  grpc::ClientContext holder2_context;
  std::thread holder2([&] {
    v1::PlanGraspResponse r;
    (void)stub->PlanGrasp(&holder2_context, endless, &r);
  });
  ASSERT_TRUE(await("graspd_solves_in_flight", 1));
  {
    grpc::ClientContext context;
    grpc::Status s;
    std::thread waiting([&] {
      v1::PlanGraspResponse r;
      s = stub->PlanGrasp(&context, PaperRequest(), &r);
    });
    ASSERT_TRUE(await("graspd_solves_queued", 1));
    context.TryCancel();
    waiting.join();
    EXPECT_EQ(s.error_code(), StatusCode::CANCELLED);
    EXPECT_TRUE(await("graspd_solves_queued", 0));
  }
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
    v1::PlanGraspResponse r;
    EXPECT_EQ(stub->PlanGrasp(&context, PaperRequest(), &r).error_code(), StatusCode::DEADLINE_EXCEEDED);
    EXPECT_TRUE(await("graspd_solves_queued", 0));
  }
  EXPECT_EQ(gauge("graspd_solves_in_flight"), 1);  // the holder still has the slot
  holder2_context.TryCancel();
  holder2.join();
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
}

// --max-queue-wait: a call that waited that long without a slot is refused, naming the flag.
// One client's flood does not refuse another (fairness by caller: SolveQueue). Two bearer tokens,
// two callers: "flood" holds the one slot and fills the queue (3), and one more of its calls is
// refused as before; then the operator's call, finding the queue full, takes the place of the
// flood's newest (which is refused) instead of being refused itself, and is served once the slot
// frees. Decided by the queue, not by timing: every step is seen (gauges) before the next.
TEST(Graspd, AFloodingCallerDoesNotRefuseAnother) {
  const std::string dir = MakeTempDir();
  WriteFile(dir + "/tokens", "flood-token\noperator-token\n");
  GraspdProcess server({"--max-concurrent-solves", "1", "--max-queued", "3", "--max-queue-wait", "60",
                        "--auth-tokens", dir + "/tokens"},
                       /*metrics=*/true);
  ASSERT_TRUE(server.serving()) << server.log();
  const int metrics_port = server.metrics_port();
  auto await = [&](const char* name, double value) {  // polls (bounded) until the gauge reads `value`
    for (int i = 0; i < 3000; ++i) {
      if (MetricValue(ScrapeMetrics(metrics_port), name) == value) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  };
  auto stub =
      v1::GraspPlannerService::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  const auto call = [&](const std::string& token, const v1::PlanGraspRequest& request, grpc::ClientContext& context,
                        v1::PlanGraspResponse* response) {
    context.AddMetadata("authorization", "Bearer " + token);
    return stub->PlanGrasp(&context, request, response);
  };
  v1::PlanGraspRequest endless = PaperRequest();
  endless.mutable_options()->set_solver(v1::SOLVER_IPOPT);
  endless.mutable_options()->set_num_starts(1000);  // ~100 s of work if nothing stops it
  endless.mutable_options()->mutable_time_budget()->set_seconds(60);
  grpc::ClientContext holder_context;
  std::thread holder([&] {
    v1::PlanGraspResponse r;
    (void)call("flood-token", endless, holder_context, &r);
  });
  ASSERT_TRUE(await("graspd_solves_in_flight", 1));
  std::vector<grpc::Status> flood(3);
  std::vector<std::thread> queued;
  for (int i = 0; i < 3; ++i) {
    queued.emplace_back([&, i] {
      grpc::ClientContext context;
      v1::PlanGraspResponse r;
      flood[i] = call("flood-token", PaperRequest(), context, &r);
    });
    ASSERT_TRUE(await("graspd_solves_queued", i + 1));
  }
  {  // The flood's own next call: refused, the queue is full of its calls.
    grpc::ClientContext context;
    v1::PlanGraspResponse r;
    EXPECT_EQ(call("flood-token", PaperRequest(), context, &r).error_code(), StatusCode::RESOURCE_EXHAUSTED);
  }
  // The operator's: queued in the place of the flood's newest, which is refused.
  grpc::Status operator_status;
  v1::PlanGraspResponse operator_answer;
  std::thread operator_call([&] {
    grpc::ClientContext context;
    operator_status = call("operator-token", PaperRequest(), context, &operator_answer);
  });
  queued[2].join();
  EXPECT_EQ(flood[2].error_code(), StatusCode::RESOURCE_EXHAUSTED) << flood[2].error_message();
  ASSERT_TRUE(await("graspd_solves_queued", 3));
  holder_context.TryCancel();
  holder.join();
  operator_call.join();
  for (int i = 0; i < 2; ++i) queued[i].join();
  ASSERT_TRUE(operator_status.ok()) << operator_status.error_message();
  EXPECT_EQ(operator_answer.status(), v1::PLAN_STATUS_OPTIMAL);
  for (int i = 0; i < 2; ++i) EXPECT_TRUE(flood[i].ok()) << i << ": " << flood[i].error_message();
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
  // The log names each call's caller by its token's place in the file, never the token.
  EXPECT_NE(server.log().find("caller=token:0"), std::string::npos);
  EXPECT_NE(server.log().find("caller=token:1"), std::string::npos);
  EXPECT_EQ(server.log().find("operator-token"), std::string::npos);
}

TEST(Graspd, AQueuedCallWaitsAtMostTheQueueWait) {
  GraspdProcess server({"--max-concurrent-solves", "1", "--max-queue-wait", "0.2"}, /*metrics=*/true);
  ASSERT_TRUE(server.serving()) << server.log();
  SlotHolder holder(server);
  ASSERT_TRUE(holder.held());
  client::GraspClient c(server.address());
  v1::PlanGraspResponse r;
  const grpc::Status s = c.PlanGrasp(PaperRequest(), &r);
  EXPECT_EQ(s.error_code(), StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(s.error_message().find("--max-queue-wait"), std::string::npos) << s.error_message();
  EXPECT_EQ(MetricValue(ScrapeMetrics(server.metrics_port()), R"(graspd_rejected_requests_total{reason="queue_timeout"})"), 1);
  holder.Release();
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
}

// Cancellation and deadlines reach the solver: the only solve slot is free again at once.
TEST(Graspd, CancelAndDeadlineStopTheSolve) {
  GraspdProcess server({"--max-concurrent-solves", "1", "--max-queued", "0"}, /*metrics=*/true);
  ASSERT_TRUE(server.serving()) << server.log();
  auto stub =
      v1::GraspPlannerService::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  v1::PlanGraspRequest long_request = PaperRequest();
  long_request.mutable_options()->set_solver(v1::SOLVER_IPOPT);
  long_request.mutable_options()->set_num_starts(1000);  // ~100 s of work if nothing stops it
  client::GraspClient probe(server.address());
  // True once a one-start plan is admitted, polling for at most `within`.
  auto slot_free_within = [&](std::chrono::milliseconds within) {
    v1::PlanGraspRequest quick = PaperRequest();
    quick.mutable_options()->set_num_starts(1);
    const auto end = std::chrono::steady_clock::now() + within;
    while (std::chrono::steady_clock::now() < end) {
      v1::PlanGraspResponse r;
      if (probe.PlanGrasp(quick, &r).ok()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  };

  // A condition seen through graspd's metrics: the long solve holds the one slot.
  auto in_flight = [&] { return MetricValue(ScrapeMetrics(server.metrics_port()), "graspd_solves_in_flight"); };
  auto wait_for = [&](auto&& condition) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(60 * testing::kSlowdown);
    while (!condition()) {
      if (std::chrono::steady_clock::now() > end) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return true;
  };
  // graspd's own word that the solve stopped for this reason: the call's log line (written when
  // its handler returns, which a solve that ran on would delay by ~100 s).
  auto logged = [&](const std::string& text) { return server.log().find(text) != std::string::npos; };
  {
    grpc::ClientContext context;
    context.AddMetadata("x-request-id", "to-cancel");
    std::thread canceller([&] {
      EXPECT_TRUE(wait_for([&] { return in_flight() == 1; })) << "the long solve never started";
      context.TryCancel();
    });
    v1::PlanGraspResponse response;
    const grpc::Status s = stub->PlanGrasp(&context, long_request, &response);
    canceller.join();
    EXPECT_EQ(s.error_code(), StatusCode::CANCELLED);
    EXPECT_TRUE(wait_for([&] { return logged("error=\"client cancelled\""); })) << server.log();
    EXPECT_TRUE(wait_for([&] { return in_flight() == 0; }));
    EXPECT_TRUE(slot_free_within(std::chrono::milliseconds(2000 * testing::kSlowdown)));
  }
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
    context.AddMetadata("x-request-id", "to-expire");
    v1::PlanGraspResponse response;
    const grpc::Status s = stub->PlanGrasp(&context, long_request, &response);
    EXPECT_EQ(s.error_code(), StatusCode::DEADLINE_EXCEEDED);
    EXPECT_TRUE(wait_for([&] { return logged("error=\"deadline exceeded during the solve\""); })) << server.log();
    EXPECT_TRUE(wait_for([&] { return in_flight() == 0; }));
    EXPECT_TRUE(slot_free_within(std::chrono::milliseconds(2000 * testing::kSlowdown)));
  }
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
  const std::string log = server.log();
  EXPECT_NE(log.find("request_id=to-cancel peer"), std::string::npos) << log;
  EXPECT_NE(log.find("error=\"client cancelled\""), std::string::npos) << log;
  EXPECT_NE(log.find("error=\"deadline exceeded during the solve\""), std::string::npos) << log;
}

TEST(Graspd, SigtermWithTwentyRequestsInFlight) {
  GraspdProcess server({"--max-concurrent-solves", "64", "--shutdown-grace", "30"}, /*metrics=*/true);
  ASSERT_TRUE(server.serving()) << server.log();
  const int metrics_port = server.metrics_port();
  ASSERT_GT(metrics_port, 0) << server.log();
  std::atomic<int> completed{0}, unavailable{0}, other{0}, started{0};
  std::mutex mutex;
  std::vector<std::string> others;  // what the other calls answered
  std::vector<std::thread> threads;
  for (int i = 0; i < 20; ++i) {
    threads.emplace_back([&] {
      client::GraspClient c(server.address());
      client::CallOptions options;
      options.timeout = std::chrono::seconds(60);
      v1::PlanGraspResponse response;
      v1::PlanGraspRequest request = PaperRequest();
      request.mutable_options()->set_solver(v1::SOLVER_IPOPT);  // ~0.1 s each, one at a time: in flight
      // A budget of its own: Ipopt's solves wait for each other, and under TSan the last ones would
      // otherwise reach graspd's 5 s --max-solve-time cap, cut short (FEASIBLE, not OPTIMAL).
      request.mutable_options()->mutable_time_budget()->set_seconds(30);
      ++started;
      const grpc::Status s = c.PlanGrasp(request, &response, options);
      if (s.ok() && response.status() == v1::PLAN_STATUS_OPTIMAL) {
        ++completed;
      } else if (s.error_code() == StatusCode::UNAVAILABLE) {
        ++unavailable;
      } else {
        ++other;
        const std::lock_guard<std::mutex> lock(mutex);
        others.push_back(s.ok() ? "OK, " + response.message() : std::string(client::StatusCodeName(s.error_code())) + ": " + s.error_message());
      }
    });
  }
  while (started.load() < 20) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  // SIGTERM once graspd says solves are in progress (its own gauge; a fixed wait was too short
  // under TSan on a busy machine), with a bound.
  double in_flight = 0;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < end) {
    in_flight = MetricValue(ScrapeMetrics(metrics_port), "graspd_solves_in_flight");
    if (in_flight >= 1) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_GE(in_flight, 1) << "no call reached a solve within 60 s";
  const int code = server.Stop(SIGTERM, std::chrono::seconds(60));
  for (std::thread& t : threads) t.join();  // none hangs: each has returned
  EXPECT_EQ(code, 0) << server.log();
  EXPECT_EQ(completed.load() + unavailable.load(), 20);
  EXPECT_EQ(other.load(), 0) << ::testing::PrintToString(others) << "\n" << server.log();
  EXPECT_GE(completed.load(), 1);  // those in flight were finished, not dropped
  EXPECT_NE(server.log().find("draining"), std::string::npos);
}

// A graspd that served a plan to a client that keeps its channel open, and (with metrics) a scrape
// and an idle connection left open on its metrics port, exits soon after SIGTERM, whatever its
// grace (30 s here): gRPC's graceful GOAWAY waited 5 s for such a client, the metrics server held
// the exit for its 2 s poll quantum (an idle connection a worker for up to 30 s). Timed as the
// least of three tries, against bounds well above the 0.5 s graspd allows an idle server.
// SIGTERM with a call in flight that would run for a minute: on a channel opened before, health
// says NOT_SERVING while graspd drains (seen, not inferred from a failed check), and when
// --shutdown-grace (1 s) ends the call is cut (not OK: left alone it would have been answered
// OK after its 60 s budget) and graspd exits 0.
TEST(Graspd, DrainingSaysNotServingAndTheGraceCutsTheCallsLeft) {
  GraspdProcess server({"--max-concurrent-solves", "1", "--shutdown-grace", "1"}, /*metrics=*/true);
  ASSERT_TRUE(server.serving()) << server.log();
  auto channel = grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials());
  client::GraspClient health(channel);
  ServingStatus serving{};
  ASSERT_TRUE(health.Health(&serving).ok());
  ASSERT_EQ(serving, ::grpc::health::v1::HealthCheckResponse::SERVING);
  v1::PlanGraspRequest minute = PaperRequest();
  minute.mutable_options()->set_solver(v1::SOLVER_IPOPT);
  minute.mutable_options()->set_num_starts(1000);
  minute.mutable_options()->mutable_time_budget()->set_seconds(60);
  grpc::Status long_status;
  std::thread caller([&] {
    client::GraspClient c(server.address());
    client::CallOptions options;
    options.timeout = std::chrono::seconds(120);
    v1::PlanGraspResponse r;
    long_status = c.PlanGrasp(minute, &r, options);
  });
  ASSERT_TRUE(AwaitMetric(server.metrics_port(), "graspd_solves_in_flight", 1,
                          std::chrono::seconds(60 * testing::kSlowdown)));
  kill(server.pid(), SIGTERM);
  bool not_serving = false;
  for (const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(30 * testing::kSlowdown);
       !not_serving && std::chrono::steady_clock::now() < end;) {
    if (!health.Health(&serving).ok()) break;  // gone already: the loop ends without having seen it
    not_serving = serving == ::grpc::health::v1::HealthCheckResponse::NOT_SERVING;
    if (!not_serving) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_TRUE(not_serving) << "health never said NOT_SERVING while draining";
  caller.join();
  EXPECT_FALSE(long_status.ok()) << "the call outlived --shutdown-grace and was answered";
  EXPECT_TRUE(long_status.error_code() == StatusCode::CANCELLED || long_status.error_code() == StatusCode::UNAVAILABLE)
      << long_status.error_code() << " " << long_status.error_message();
  EXPECT_EQ(server.WaitForExit(std::chrono::seconds(60)), 0) << server.log();
}

TEST(Graspd, StopMeansStop) {
  const auto stop_seconds = [](bool metrics) {
    GraspdProcess server({"--shutdown-grace", "30"}, metrics);
    EXPECT_TRUE(server.serving()) << server.log();
    client::GraspClient c(server.address());
    v1::PlanGraspResponse answer;
    EXPECT_TRUE(c.PlanGrasp(PaperRequest(), &answer).ok());
    int idle = -1;
    if (metrics) {
      EXPECT_FALSE(ScrapeMetrics(server.metrics_port()).empty());
      idle = socket(AF_INET, SOCK_STREAM, 0);
      sockaddr_in to{};
      to.sin_family = AF_INET;
      to.sin_port = htons(static_cast<uint16_t>(server.metrics_port()));
      to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      EXPECT_EQ(connect(idle, reinterpret_cast<const sockaddr*>(&to), sizeof to), 0);
    }
    const auto start = std::chrono::steady_clock::now();
    EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(60)), 0) << server.log();
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (idle >= 0) close(idle);
    return seconds;
  };
  double least_plain = std::numeric_limits<double>::infinity(), least_extra = least_plain;
  for (int attempt = 0; attempt < 3; ++attempt) {
    const double plain = stop_seconds(false), with_metrics = stop_seconds(true);
    std::cout << "stop after SIGTERM: " << plain << " s, with the metrics endpoint " << with_metrics << " s\n";
    least_plain = std::min(least_plain, plain);
    least_extra = std::min(least_extra, with_metrics - plain);
  }
  EXPECT_LT(least_plain, 2.5);
  EXPECT_LT(least_extra, 0.5);
}

// graspd's and graspbench's rows of the exit-code table (exit_codes.h): 0 (--help, --version; a
// drain in Graspd.StopMeansStop), 1 cannot serve, 2 usage (CLI11's own codes, 105-109, are not
// used), 3 graspbench calls not OK.
TEST(Graspd, ExitCodesOfGraspdAndGraspbench) {
  for (const char* binary : {GRASPD_PATH, GRASPBENCH_PATH}) {
    const std::string name = std::filesystem::path(binary).filename().string();
    const CommandResult version = RunCommand({binary, "--version"});
    EXPECT_EQ(version.exit_code, 0) << name;
    EXPECT_EQ(version.out, name + " " GRASPPLAN_VERSION "\n");
    EXPECT_EQ(RunCommand({binary, "--help"}).exit_code, 0) << name;
    EXPECT_EQ(RunCommand({binary, "--bogus"}).exit_code, 2) << name;  // CLI11: 109 (extras)
  }
  EXPECT_EQ(RunCommand({GRASPD_PATH, "--max-queued", "x"}).exit_code, 2);        // CLI11: 105 (conversion)
  EXPECT_EQ(RunCommand({GRASPD_PATH, "--max-queued", "99999"}).exit_code, 2);    // CLI11: 105 (validation)
  EXPECT_EQ(RunCommand({GRASPD_PATH, "--log-level", "loud"}).exit_code, 2);
  EXPECT_EQ(RunCommand({GRASPD_PATH, "--listen", "unix:" + MakeTempDir() + "/no-dir/s.sock"}).exit_code, 1);
  EXPECT_EQ(RunCommand({GRASPD_PATH, "--listen", "127.0.0.1:0", "--hands-dir", "/nonexistent-dir"}).exit_code, 1);
  EXPECT_EQ(RunCommand({GRASPBENCH_PATH, "--request", "/nonexistent.json"}).exit_code, 2);
  EXPECT_EQ(RunCommand({GRASPBENCH_PATH, "--server", "127.0.0.1:1", "--request", kPaperFile, "--duration", "0.2",
                        "--timeout", "0.5", "--max-requests", "3"})
                .exit_code,
            3);
}

TEST(Graspd, BrokenHandsDirectoryStopsStartUp) {
  const std::string dir = MakeTempDir();
  WriteFile(dir + "/a_good.hand.json",
            R"({"id": "dclaw", "urdf_file": ")" + std::string(GRASP_SHARED_DIR) +
                R"(/hands/dclaw_gripper/dclaw_gripper.urdf", "palm_link": "base_link",
      "fingers": [{"name": "f1", "tip_link": "link_f1_head"}]})");
  WriteFile(dir + "/b_bad.hand.json",
            R"({"id": "claw2", "urdf_file": ")" + std::string(GRASP_SHARED_DIR) +
                R"(/hands/dclaw_gripper/dclaw_gripper.urdf", "palm_link": "base_link",
      "fingers": [{"name": "f1", "tip_link": "link_f9_head"}]})");
  GraspdProcess server({"--hands-dir", dir});
  EXPECT_FALSE(server.serving());
  EXPECT_EQ(server.exit_code(), 1);
  EXPECT_NE(server.log().find("b_bad.hand.json: fingers[0] ('f1').tip_link: no link 'link_f9_head'"),
            std::string::npos)
      << server.log();

  WriteFile(dir + "/b_bad.hand.json", R"({"id": "claw2", "palm_lnk": "x"})");
  GraspdProcess typo({"--hands-dir", dir});
  EXPECT_FALSE(typo.serving());
  EXPECT_NE(typo.log().find("b_bad.hand.json: not a HandDescription in proto3 JSON"), std::string::npos)
      << typo.log();
}

// The project's six hand manifests: graspd loads them all, and an inline description of a hand
// plans exactly as the same hand loaded from the hands directory.
TEST(Graspd, InlineHandEqualsHandsDirectoryHand) {
  const std::string hands_dir = std::string(GRASP_TEST_DATA_DIR) + "/hands";
  GraspdProcess server({"--hands-dir", hands_dir});
  ASSERT_TRUE(server.serving()) << server.log();
  const CommandResult hands = RunCommand({GRASPCTL_PATH, "--server", server.address(), "hands"});
  ASSERT_EQ(hands.exit_code, 0) << hands.err;
  std::vector<std::string> ids;
  const auto listed = ParseJson<v1::ListHandsResponse>(hands.out);
  for (const v1::HandInfo& h : listed.hands()) ids.push_back(h.id());
  EXPECT_EQ(ids,
            (std::vector<std::string>{"allegro", "barrett", "bh3", "bh3-paper", "dclaw", "leap", "robotiq3f", "shadow"}));

  v1::PlanGraspRequest by_id;
  by_id.mutable_hand()->set_hand_id("allegro");
  // Contacts at the mid-range fingertips (FK_TIPS.md), the palm start 1 cm off.
  const std::pair<const char*, Eigen::Vector3d> tips[] = {{"index", {0.1053, 0.0469, 0.0376}},
                                                          {"middle", {0.1053, 0.0, 0.0400}},
                                                          {"ring", {0.1053, -0.0469, 0.0376}},
                                                          {"thumb", {0.0887, 0.0541, 0.0004}}};
  for (const auto& [finger, p] : tips) {
    v1::Contact* c = by_id.add_contacts();
    c->set_finger(finger);
    c->mutable_position()->set_x(p.x());
    c->mutable_position()->set_y(p.y());
    c->mutable_position()->set_z(p.z());
  }
  by_id.mutable_human()->mutable_palm_pose()->mutable_position()->set_z(0.01);
  // The human palm on the manifest's palm frame (90° about y: its +z, the approach axis, is the
  // palm link's +x), so that the robot's palm link keeps the world's orientation.
  by_id.mutable_human()->mutable_palm_pose()->mutable_orientation()->set_y(std::sqrt(0.5));
  by_id.mutable_human()->mutable_palm_pose()->mutable_orientation()->set_w(std::sqrt(0.5));
  by_id.mutable_options()->set_scale(1.0);

  v1::PlanGraspRequest inline_hand = by_id;
  v1::HandDescription* d = inline_hand.mutable_hand()->mutable_description();
  ASSERT_TRUE(
      google::protobuf::util::JsonStringToMessage(ReadFile(hands_dir + "/allegro_right.hand.json"), d).ok());
  d->set_urdf(ReadFile(hands_dir + "/" + d->urdf_file()));  // replaces urdf_file (a oneof)

  client::GraspClient c(server.address());
  v1::PlanGraspResponse a, b;
  ASSERT_TRUE(c.PlanGrasp(by_id, &a).ok());
  const grpc::Status s = c.PlanGrasp(inline_hand, &b);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(a.status(), v1::PLAN_STATUS_OPTIMAL) << a.message();
  EXPECT_GT(a.dexterity(), 0.99);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(WithoutTiming(a), WithoutTiming(b)));
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
}

TEST(Graspd, JsonLogLines) {
  GraspdProcess server({"--log-format", "json"});
  ASSERT_TRUE(server.serving()) << server.log();
  client::GraspClient c(server.address());
  v1::ListHandsResponse hands;
  client::CallOptions options;
  options.request_id = "json-7";
  ASSERT_TRUE(c.ListHands(&hands, options).ok());
  // An error message with quotes and a backslash in it (the hand id echoed).
  v1::PlanGraspRequest bad = PaperRequest();
  bad.mutable_hand()->set_hand_id(R"(no"such\hand)");
  v1::PlanGraspResponse response;
  EXPECT_FALSE(c.PlanGrasp(bad, &response).ok());
  EXPECT_EQ(server.Stop(SIGINT, std::chrono::seconds(30)), 0);
  const std::string log = server.log();
  EXPECT_NE(log.find(R"("event":"rpc","method":"ListHands","request_id":"json-7")"), std::string::npos)
      << log;
  // Every line is one JSON object with its time, level and event; the failed plan's error
  // reads back as the text it was, quotes and backslash included.
  std::istringstream lines(log);
  int parsed = 0;
  std::string error;
  for (std::string line; std::getline(lines, line);) {
    google::protobuf::Struct object;
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(line, &object).ok()) << line;
    ++parsed;
    for (const char* key : {"time", "level", "event"})
      EXPECT_EQ(object.fields().count(key), 1u) << key << " missing: " << line;
    const auto& f = object.fields();
    if (f.count("method") && f.at("method").string_value() == "PlanGrasp" && f.count("error"))
      error = f.at("error").string_value();
  }
  EXPECT_GE(parsed, 4);  // started, two RPCs, stopping
  EXPECT_NE(error.find(R"(no"such\hand)"), std::string::npos) << error << "\n" << log;
}

}  // namespace
}  // namespace grasp::testing

namespace grasp::testing {
namespace {

// Certificates made here with openssl: a CA, a server certificate for 127.0.0.1 and localhost, a
// client certificate, and a second CA that signed neither.
struct Pki {
  std::string dir;
  bool ok = false;
};

Pki MakePki() {
  Pki p;
  p.dir = MakeTempDir();
  const std::string d = p.dir;
  const std::string script =
      "set -e; cd '" + d + "'\n"
      "openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 2 -subj /CN=graspplan-test-ca 2>/dev/null\n"
      "openssl req -x509 -newkey rsa:2048 -nodes -keyout other.key -out other.pem -days 2 -subj /CN=other-ca 2>/dev/null\n"
      "printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\\n' > san.ext\n"
      "openssl req -newkey rsa:2048 -nodes -keyout server.key -out server.csr -subj /CN=localhost 2>/dev/null\n"
      "openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 2 -extfile san.ext 2>/dev/null\n"
      "openssl req -newkey rsa:2048 -nodes -keyout client.key -out client.csr -subj /CN=operator 2>/dev/null\n"
      "openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out client.pem -days 2 2>/dev/null\n"
      "printf '# operators\\nsecret-token-1\\n\\n  secret-token-2  \\n' > tokens.txt\n"
      "printf 'secret-token-2\\n' > good.token; printf 'wrong-token\\n' > bad.token\n";
  p.ok = RunCommand({"/bin/sh", "-c", script}).exit_code == 0;
  return p;
}

CommandResult Ctl(const GraspdProcess& server, std::vector<std::string> args) {
  args.insert(args.begin(), {GRASPCTL_PATH, "--server", server.address(), "--timeout", "5"});
  return RunCommand(args);
}

TEST(Graspd, MutualTlsAndBearerTokens) {
  const Pki pki = MakePki();
  ASSERT_TRUE(pki.ok) << "openssl failed in " << pki.dir;
  const std::string d = pki.dir + "/";
  GraspdProcess server({"--tls-cert", d + "server.pem", "--tls-key", d + "server.key", "--tls-client-ca",
                        d + "ca.pem", "--auth-tokens", d + "tokens.txt"});
  ASSERT_TRUE(server.serving()) << server.log();
  const std::vector<std::string> client_cert = {"--tls-ca", d + "ca.pem", "--tls-cert", d + "client.pem",
                                                "--tls-key", d + "client.key"};
  const auto with = [&](std::vector<std::string> a, const std::vector<std::string>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
  };
  const std::vector<std::string> plan = {"plan", kPaperFile};

  // The right CA, certificate and token: answered.
  const CommandResult ok = Ctl(server, with(with(client_cert, {"--token-file", d + "good.token"}), plan));
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_NE(ok.out.find("PLAN_STATUS_OPTIMAL"), std::string::npos);
  // Health needs no token.
  EXPECT_EQ(Ctl(server, with(client_cert, {"health"})).exit_code, 0);
  // No token, or a wrong one: UNAUTHENTICATED.
  const CommandResult none = Ctl(server, with(client_cert, plan));
  EXPECT_EQ(none.exit_code, 3);
  EXPECT_NE(none.err.find("UNAUTHENTICATED"), std::string::npos) << none.err;
  const CommandResult wrong = Ctl(server, with(with(client_cert, {"--token-file", d + "bad.token"}), plan));
  EXPECT_NE(wrong.err.find("UNAUTHENTICATED"), std::string::npos) << wrong.err;
  // Plaintext to a TLS server: refused (UNAVAILABLE: no TLS handshake).
  const CommandResult plain = Ctl(server, with({"--token-file", d + "good.token"}, plan));
  EXPECT_EQ(plain.exit_code, 5);  // no answer
  EXPECT_NE(plain.err.find("UNAVAILABLE"), std::string::npos) << plain.err;
  // TLS without a client certificate: refused by mutual TLS.
  const CommandResult no_cert = Ctl(server, with({"--tls-ca", d + "ca.pem", "--token-file", d + "good.token"}, plan));
  EXPECT_EQ(no_cert.exit_code, 5) << no_cert.err;
  // A client that trusts another CA refuses the server.
  const CommandResult other_ca = Ctl(
      server, with({"--tls-ca", d + "other.pem", "--tls-cert", d + "client.pem", "--tls-key", d + "client.key",
                    "--token-file", d + "good.token"},
                   plan));
  EXPECT_EQ(other_ca.exit_code, 5) << other_ca.err;
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
  EXPECT_NE(server.log().find("tls=mutual auth=bearer"), std::string::npos) << server.log();
}

// The TCP ports a process listens on: its socket inodes (/proc/PID/fd) found in LISTEN state (0A)
// in /proc/PID/net/tcp and tcp6.
std::vector<int> ListeningPorts(int pid) {
  std::set<std::string> inodes;
  const std::string fd_dir = "/proc/" + std::to_string(pid) + "/fd";
  for (const auto& entry : std::filesystem::directory_iterator(fd_dir)) {
    std::error_code error;
    const std::string target = std::filesystem::read_symlink(entry.path(), error).string();
    if (!error && target.rfind("socket:[", 0) == 0) inodes.insert(target.substr(8, target.size() - 9));
  }
  std::vector<int> ports;
  for (const char* table : {"tcp", "tcp6"}) {
    std::istringstream lines(ReadFileIfPresent("/proc/" + std::to_string(pid) + "/net/" + table));
    std::string line;
    std::getline(lines, line);  // the header
    while (std::getline(lines, line)) {
      std::istringstream f(line);
      std::string slot, local, remote, state, queues, timer, retransmits, uid, timeout, inode;
      f >> slot >> local >> remote >> state >> queues >> timer >> retransmits >> uid >> timeout >> inode;
      if (state == "0A" && inodes.count(inode) > 0)
        ports.push_back(std::stoi(local.substr(local.rfind(':') + 1), nullptr, 16));
    }
  }
  return ports;
}

// Port 0 picks one free port, the one graspd reports (--port-file), and the only one it listens on: also
// for a name and for the any-address, which resolve to more than one address.
TEST(Graspd, PortZeroListensOnOnePortTheReportedOne) {
  for (const std::string listen : {"127.0.0.1:0", "localhost:0", "[::]:0", "0.0.0.0:0"}) {
    GraspdProcess server({"--listen", listen});
    ASSERT_TRUE(server.serving()) << listen << ": " << server.log();
    EXPECT_EQ(ListeningPorts(server.pid()), std::vector<int>{server.port()}) << listen;
    client::GraspClient c(server.address());
    v1::ListHandsResponse hands;
    EXPECT_TRUE(c.ListHands(&hands).ok()) << listen;
  }
}

TEST(Graspd, TlsFlagsAreChecked) {
  const Pki pki = MakePki();
  ASSERT_TRUE(pki.ok);
  const std::string d = pki.dir + "/";
  const CommandResult key_only = RunCommand({GRASPD_PATH, "--listen", "127.0.0.1:0", "--tls-key", d + "server.key"});
  EXPECT_EQ(key_only.exit_code, 2);
  EXPECT_NE(key_only.err.find("--tls-cert and --tls-key go together"), std::string::npos) << key_only.err;
  const CommandResult missing =
      RunCommand({GRASPD_PATH, "--listen", "127.0.0.1:0", "--auth-tokens", d + "no-such-file"});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.err.find("cannot read"), std::string::npos) << missing.err;
  // TLS alone (no client certificates asked): a client with the CA is answered.
  GraspdProcess server({"--tls-cert", d + "server.pem", "--tls-key", d + "server.key"});
  ASSERT_TRUE(server.serving()) << server.log();
  EXPECT_EQ(Ctl(server, {"--tls-ca", d + "ca.pem", "plan", kPaperFile}).exit_code, 0);
  EXPECT_EQ(Ctl(server, {"plan", kPaperFile}).exit_code, 5);  // plaintext refused: no answer
}

// A key pair gRPC cannot use stops start-up (exit 2, the flag and the file named) instead of a
// server whose every handshake hangs: garbage, a key that is another certificate's, a certificate
// file holding only a key, an encrypted key, a broken client CA.
TEST(Graspd, ABadTlsKeyPairStopsStartUp) {
  const Pki pki = MakePki();
  ASSERT_TRUE(pki.ok);
  const std::string d = pki.dir + "/";
  WriteFile(d + "garbage.pem", "-----BEGIN CERTIFICATE-----\nbm90IGEgY2VydGlmaWNhdGU=\n-----END CERTIFICATE-----\n");
  WriteFile(d + "text.pem", "hello\n");
  ASSERT_EQ(RunCommand({"/bin/sh", "-c",
                        "openssl pkey -in '" + d + "server.key' -aes256 -passout pass:secret -out '" + d +
                            "encrypted.key'"})
                .exit_code,
            0);
  struct Case {
    std::vector<std::string> flags;
    std::string said;
  };
  const std::vector<Case> cases = {
      {{"--tls-cert", d + "garbage.pem", "--tls-key", d + "server.key"}, "--tls-cert " + d + "garbage.pem: no PEM certificate"},
      {{"--tls-cert", d + "text.pem", "--tls-key", d + "server.key"}, "--tls-cert " + d + "text.pem: no PEM certificate"},
      {{"--tls-cert", d + "server.key", "--tls-key", d + "server.key"}, "--tls-cert " + d + "server.key: no PEM certificate"},
      {{"--tls-cert", d + "server.pem", "--tls-key", d + "other.key"},
       "--tls-key " + d + "other.key does not match the certificate in --tls-cert " + d + "server.pem"},
      {{"--tls-cert", d + "server.pem", "--tls-key", d + "server.pem"}, "--tls-key " + d + "server.pem: not an unencrypted PEM private key"},
      {{"--tls-cert", d + "server.pem", "--tls-key", d + "encrypted.key"},
       "--tls-key " + d + "encrypted.key: not an unencrypted PEM private key"},
      {{"--tls-cert", d + "server.pem", "--tls-key", d + "server.key", "--tls-client-ca", d + "garbage.pem"},
       "--tls-client-ca " + d + "garbage.pem: no PEM certificate"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> argv = {GRASPD_PATH, "--listen", "127.0.0.1:0"};
    argv.insert(argv.end(), c.flags.begin(), c.flags.end());
    const CommandResult r = RunCommand(argv, "", std::chrono::seconds(30));
    EXPECT_EQ(r.exit_code, 2) << c.said << "\n" << r.err;
    EXPECT_NE(r.err.find(c.said), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("serving"), std::string::npos) << r.err;
  }
  // A chain (server certificate, then the CA's) is a good certificate file.
  WriteFile(d + "chain.pem", ReadFileIfPresent(d + "server.pem") + ReadFileIfPresent(d + "ca.pem"));
  GraspdProcess server({"--tls-cert", d + "chain.pem", "--tls-key", d + "server.key"});
  ASSERT_TRUE(server.serving()) << server.log();
  EXPECT_EQ(Ctl(server, {"--tls-ca", d + "ca.pem", "health"}).exit_code, 0);
}

// gRPC's own log lines come out in graspd's format: with --log-format json, every line on stderr is
// one JSON object, gRPC's as event "grpc" (here its error for a socket it cannot bind).
TEST(Graspd, GrpcLogLinesAreGraspdsToo) {
  const std::string socket = MakeTempDir() + "/no-such-dir/graspd.sock";
  const CommandResult r = RunCommand({GRASPD_PATH, "--log-format", "json", "--listen", "unix:" + socket}, "",
                                     std::chrono::seconds(30));
  EXPECT_EQ(r.exit_code, 1) << r.err;
  std::istringstream lines(r.err);
  int grpc_lines = 0;
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("graspd: ", 0) == 0) continue;  // the one line for a person, after the log
    google::protobuf::Struct parsed;
    EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(line, &parsed).ok()) << line;
    const auto event = parsed.fields().find("event");
    if (event != parsed.fields().end() && event->second.string_value() == "grpc") ++grpc_lines;
  }
  EXPECT_GE(grpc_lines, 1) << r.err;
}

}  // namespace
}  // namespace grasp::testing

namespace grasp::testing {
namespace {

TEST(Graspd, OpenStreamsAreBounded) {
  GraspdProcess server({"--max-streams", "1"});
  ASSERT_TRUE(server.serving()) << server.log();
  client::GraspClient c(server.address());
  grpc::ClientContext first_context;
  first_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto first = c.StreamPlanGrasp(&first_context);
  ASSERT_TRUE(first->Write(PaperRequest()));
  v1::PlanGraspResponse answer;
  ASSERT_TRUE(first->Read(&answer));  // the first stream is open and served
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    auto second = c.StreamPlanGrasp(&context);
    second->WritesDone();
    v1::PlanGraspResponse none;
    EXPECT_FALSE(second->Read(&none));
    const grpc::Status s = second->Finish();
    EXPECT_EQ(s.error_code(), StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_NE(s.error_message().find("--max-streams"), std::string::npos) << s.error_message();
  }
  first->WritesDone();
  EXPECT_FALSE(first->Read(&answer));
  EXPECT_TRUE(first->Finish().ok());
  // Its slot is free again.
  grpc::ClientContext third_context;
  third_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto third = c.StreamPlanGrasp(&third_context);
  ASSERT_TRUE(third->Write(PaperRequest()));
  EXPECT_TRUE(third->Read(&answer));
  EXPECT_EQ(answer.status(), v1::PLAN_STATUS_OPTIMAL);
  third->WritesDone();
  EXPECT_TRUE(third->Finish().ok());
}

void ExpectLimit(client::GraspClient& c, const v1::PlanGraspRequest& request, const std::string& message) {
  v1::PlanGraspResponse response;
  const grpc::Status s = c.PlanGrasp(request, &response);
  EXPECT_EQ(s.error_code(), StatusCode::INVALID_ARGUMENT) << message;
  EXPECT_NE(s.error_message().find(message), std::string::npos) << s.error_message();
}

TEST(Graspd, RequestLimitsAreFlagsNamedInTheirErrors) {
  GraspdProcess server({"--max-contacts", "2", "--max-starts", "10", "--max-time-budget", "0.5",
                        "--max-urdf-bytes", "2048"});
  ASSERT_TRUE(server.serving()) << server.log();
  client::GraspClient c(server.address());
  ExpectLimit(c, PaperRequest(), "contacts: at most 2 contacts, got 3 (graspd --max-contacts)");
  v1::PlanGraspRequest two = PaperRequest();
  two.mutable_contacts()->RemoveLast();
  v1::PlanGraspRequest starts = two;
  starts.mutable_options()->set_num_starts(11);
  ExpectLimit(c, starts, "options.num_starts: expected 1 to 10 (unset: the solver's default), got 11 (graspd --max-starts)");
  v1::PlanGraspRequest budget = two;
  budget.mutable_options()->mutable_time_budget()->set_seconds(1);
  ExpectLimit(c, budget, "options.time_budget: over the limit of 0.5");
  ExpectLimit(c, budget, "(graspd --max-time-budget)");
  ExpectLimit(c, InlineDclawRequest(), "hand.description.urdf:");
  ExpectLimit(c, InlineDclawRequest(), "over the limit of 2048 (graspd --max-urdf-bytes)");
  // Within every limit the same server plans.
  v1::PlanGraspResponse response;
  two.mutable_options()->set_num_starts(10);
  const grpc::Status ok = c.PlanGrasp(two, &response);
  EXPECT_TRUE(ok.ok()) << ok.error_message();

  // The joint limit applies to inline hands (whose joints only the parsed model knows).
  GraspdProcess few_joints({"--max-joints", "2"});
  ASSERT_TRUE(few_joints.serving()) << few_joints.log();
  client::GraspClient c3(few_joints.address());
  ExpectLimit(c3, InlineDclawRequest(), "hand.description.urdf: 3 joints, over the limit of 2 (graspd --max-joints)");
  // So does the finger limit: the D'Claw described with its three fingers is refused by a graspd
  // allowing two, and served with one.
  GraspdProcess few_fingers({"--max-fingers", "2"});
  ASSERT_TRUE(few_fingers.serving()) << few_fingers.log();
  client::GraspClient c4(few_fingers.address());
  v1::PlanGraspRequest three = InlineDclawRequest();
  for (const char* f : {"f2", "f3"}) {
    v1::FingerDescription* finger = three.mutable_hand()->mutable_description()->add_fingers();
    finger->set_name(f);
    finger->set_tip_link(std::string("link_") + f + "_head");
  }
  ExpectLimit(c4, three, "hand.description.fingers: at most 2 fingers, got 3 (graspd --max-fingers)");
  const grpc::Status one_finger = c4.PlanGrasp(InlineDclawRequest(), &response);
  EXPECT_TRUE(one_finger.ok()) << one_finger.error_message();

  // Limits that cannot work together stop start-up.
  const CommandResult threads = RunCommand({GRASPD_PATH, "--listen", "127.0.0.1:0", "--max-threads", "8"});
  EXPECT_EQ(threads.exit_code, 2);
  EXPECT_NE(threads.err.find("--max-threads 8 is too few"), std::string::npos) << threads.err;
  // One owner per rule: --max-starts may lower the planner's own limit on options.num_starts, not
  // raise it past what the planner would then refuse.
  const CommandResult starts_over = RunCommand(
      {GRASPD_PATH, "--listen", "127.0.0.1:0", "--max-starts", std::to_string(grasp::kMaxStarts + 1)});
  EXPECT_NE(starts_over.exit_code, 0) << starts_over.err;  // CLI11's range check
  EXPECT_NE(starts_over.err.find("--max-starts"), std::string::npos) << starts_over.err;
}

// Waits up to `within` for the channel to leave READY; returns its last state.
grpc_connectivity_state WaitWhileReady(grpc::Channel& channel, std::chrono::milliseconds within) {
  const auto end = std::chrono::steady_clock::now() + within;
  grpc_connectivity_state state = channel.GetState(false);
  while (state == GRPC_CHANNEL_READY && std::chrono::steady_clock::now() < end) {
    channel.WaitForStateChange(state, std::chrono::system_clock::now() + std::chrono::milliseconds(100));
    state = channel.GetState(false);
  }
  return state;
}

// A raw HTTP/2 client on one connection to graspd: the preface and an empty SETTINGS, graspd's
// SETTINGS acknowledged; then it reads frames, answering graspd's PINGs or not.
class RawHttp2 {
 public:
  enum class Event { kPing, kGoaway, kClosed, kNothing };
  friend std::ostream& operator<<(std::ostream& out, Event e) {
    return out << (e == Event::kPing ? "PING" : e == Event::kGoaway ? "GOAWAY" : e == Event::kClosed ? "closed" : "nothing");
  }
  explicit RawHttp2(int port) : fd_(socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0)) {
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(static_cast<uint16_t>(port));
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    static const char kHello[] = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n\0\0\0\x04\0\0\0\0\0";
    connected_ = connect(fd_, reinterpret_cast<sockaddr*>(&to), sizeof to) == 0 && Send(kHello, sizeof kHello - 1);
  }
  ~RawHttp2() { close(fd_); }
  RawHttp2(const RawHttp2&) = delete;
  RawHttp2& operator=(const RawHttp2&) = delete;
  [[nodiscard]] bool connected() const { return connected_; }

  // The next PING (not an acknowledgement), GOAWAY or end of the connection, reading for at most
  // `bound`; graspd's PINGs acknowledged when `answer_pings`.
  Event Next(bool answer_pings, std::chrono::milliseconds bound) {
    const auto end = std::chrono::steady_clock::now() + bound;
    for (;;) {
      unsigned char header[9];
      const int got = Read(header, sizeof header, end);
      if (got <= 0) return got == 0 ? Event::kClosed : Event::kNothing;
      const std::size_t length = (std::size_t{header[0]} << 16) | (std::size_t{header[1]} << 8) | header[2];
      std::string payload(length, '\0');
      if (length > 0) {
        const int body = Read(reinterpret_cast<unsigned char*>(payload.data()), length, end);
        if (body <= 0) return body == 0 ? Event::kClosed : Event::kNothing;
      }
      const unsigned char type = header[3], flags = header[4];
      if (type == 4 && (flags & 1) == 0) {  // SETTINGS: acknowledge
        static const char kAck[] = "\0\0\0\x04\x01\0\0\0\0";
        Send(kAck, sizeof kAck - 1);
      } else if (type == 6 && (flags & 1) == 0) {  // PING
        if (answer_pings) {
          std::string ack("\0\0\x08\x06\x01\0\0\0\0", 9);
          Send((ack + payload).data(), ack.size() + payload.size());
        }
        return Event::kPing;
      } else if (type == 7) {
        return Event::kGoaway;
      }
    }
  }

 private:
  bool Send(const char* bytes, std::size_t n) { return send(fd_, bytes, n, MSG_NOSIGNAL) == static_cast<ssize_t>(n); }
  // n bytes: 1 when read, 0 at the end of the connection (or a reset), -1 when the bound passed.
  int Read(unsigned char* out, std::size_t n, std::chrono::steady_clock::time_point end) {
    for (std::size_t have = 0; have < n;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
      pollfd p{fd_, POLLIN, 0};
      if (left.count() <= 0 || poll(&p, 1, static_cast<int>(left.count())) != 1) return -1;
      const ssize_t r = recv(fd_, out + have, n - have, 0);
      if (r <= 0) return 0;
      have += static_cast<std::size_t>(r);
    }
    return 1;
  }
  int fd_;
  bool connected_ = false;
};

// --keepalive-time and --keepalive-timeout, by what graspd does on a connection without calls
// (bounds only for the waits): it PINGs a client that stays silent and then closes the connection
// after the unanswered PING; a client that answers gets a second PING on the same connection;
// with --keepalive-time 0 no PING comes before the GOAWAY of --max-connection-idle.
TEST(Graspd, KeepalivePingsFindDeadPeers) {
  constexpr auto kBound = std::chrono::seconds(30);
  using Event = RawHttp2::Event;
  {
    GraspdProcess server({"--keepalive-time", "0.3", "--keepalive-timeout", "0.3"});
    ASSERT_TRUE(server.serving()) << server.log();
    RawHttp2 silent(server.port());
    ASSERT_TRUE(silent.connected());
    EXPECT_EQ(silent.Next(false, kBound), Event::kPing);
    Event after = silent.Next(false, kBound);
    while (after == Event::kPing) after = silent.Next(false, kBound);
    EXPECT_TRUE(after == Event::kClosed || after == Event::kGoaway) << "an unanswered PING left the connection open";
    RawHttp2 answering(server.port());
    ASSERT_TRUE(answering.connected());
    EXPECT_EQ(answering.Next(true, kBound), Event::kPing);
    EXPECT_EQ(answering.Next(true, kBound), Event::kPing) << "an answered PING did not keep the connection";
  }
  GraspdProcess off({"--keepalive-time", "0", "--max-connection-idle", "0.5"});
  ASSERT_TRUE(off.serving()) << off.log();
  RawHttp2 client(off.port());
  ASSERT_TRUE(client.connected());
  EXPECT_EQ(client.Next(false, kBound), Event::kGoaway) << "a PING with --keepalive-time 0";
}

// --max-connection-age: graspd ends every connection after that long, busy or not, and lets its
// calls finish. A connection without calls (--max-connection-idle and keepalive off, so nothing
// else would end it) gets a GOAWAY; a stream open across the age goes on answering on its old
// connection after the client saw the GOAWAY (the channel leaves READY), ends OK, and the next call
// is served on a new connection. Bounds only for the waits.
TEST(Graspd, MaxConnectionAgeEndsConnectionsAndLetsTheirCallsFinish) {
  GraspdProcess server({"--max-connection-age", "0.5", "--max-connection-idle", "0", "--keepalive-time", "0",
                        "--shutdown-grace", "60"});
  ASSERT_TRUE(server.serving()) << server.log();
  RawHttp2 raw(server.port());
  ASSERT_TRUE(raw.connected());
  EXPECT_EQ(raw.Next(false, std::chrono::seconds(30)), RawHttp2::Event::kGoaway);

  auto channel = grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials());
  client::GraspClient c(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
  auto stream = c.StreamPlanGrasp(&context);
  v1::PlanGraspResponse answer;
  ASSERT_TRUE(stream->Write(PaperRequest()));
  ASSERT_TRUE(stream->Read(&answer));
  EXPECT_EQ(answer.status(), v1::PLAN_STATUS_OPTIMAL) << answer.message();
  EXPECT_NE(WaitWhileReady(*channel, std::chrono::seconds(30)), GRPC_CHANNEL_READY)
      << "graspd kept a connection past --max-connection-age";
  ASSERT_TRUE(stream->Write(PaperRequest()));
  ASSERT_TRUE(stream->Read(&answer));
  EXPECT_EQ(answer.status(), v1::PLAN_STATUS_OPTIMAL) << answer.message();
  EXPECT_EQ(answer.frame(), 1u);
  stream->WritesDone();
  const grpc::Status finished = stream->Finish();
  EXPECT_TRUE(finished.ok()) << finished.error_message();
  v1::ListHandsResponse hands;
  EXPECT_TRUE(c.ListHands(&hands).ok());
}

TEST(Graspd, IdleConnectionsAreClosed) {
  GraspdProcess server({"--max-connection-idle", "0.5"});
  ASSERT_TRUE(server.serving()) << server.log();
  auto channel = grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials());
  client::GraspClient c(channel);
  v1::ListHandsResponse hands;
  ASSERT_TRUE(c.ListHands(&hands).ok());
  EXPECT_EQ(channel->GetState(false), GRPC_CHANNEL_READY);
  EXPECT_NE(WaitWhileReady(*channel, std::chrono::seconds(5)), GRPC_CHANNEL_READY)
      << "graspd kept an idle connection open past --max-connection-idle";
  // The client reconnects when it next needs to.
  EXPECT_TRUE(c.ListHands(&hands).ok());
}

// --inline-hand-cache reaches the hand registry: two inline hands A and B planned A, B, A, A are
// parsed 4 times with a cache of 0, 3 with 1 (B pushes A out, A then B), 2 with the default;
// graspd_inline_hands_total counts each outcome, a description the loader refuses as "refused";
// out of range is a usage error.
TEST(Graspd, InlineHandCacheIsWired) {
  const v1::PlanGraspRequest a = DclawThreeFingers();
  const v1::PlanGraspRequest b = InlineDclawRequest();
  v1::PlanGraspRequest bad = b;
  bad.mutable_hand()->mutable_description()->set_palm_link("no_such_link");
  struct Case {
    std::vector<std::string> flags;
    double parsed, cached;
  };
  for (const Case& c : {Case{{"--inline-hand-cache", "0"}, 4, 0}, Case{{"--inline-hand-cache", "1"}, 3, 1},
                        Case{{}, 2, 2}}) {
    const std::string what = c.flags.empty() ? "the default" : "--inline-hand-cache " + c.flags[1];
    GraspdProcess server(c.flags, /*metrics=*/true);
    ASSERT_TRUE(server.serving()) << server.log();
    client::GraspClient client(server.address());
    for (const v1::PlanGraspRequest* r : {&a, &b, &a, &a}) {
      v1::PlanGraspResponse response;
      const grpc::Status s = client.PlanGrasp(*r, &response);
      ASSERT_TRUE(s.ok()) << what << ": " << s.error_message();
      EXPECT_EQ(response.status(), v1::PLAN_STATUS_OPTIMAL) << what << ": " << response.message();
    }
    v1::PlanGraspResponse refused;
    EXPECT_EQ(client.PlanGrasp(bad, &refused).error_code(), StatusCode::INVALID_ARGUMENT) << what;
    const std::string metrics = ScrapeMetrics(server.metrics_port());
    EXPECT_EQ(MetricValue(metrics, R"(graspd_inline_hands_total{outcome="parsed"})"), c.parsed) << what;
    EXPECT_EQ(MetricValue(metrics, R"(graspd_inline_hands_total{outcome="cached"})"), c.cached) << what;
    EXPECT_EQ(MetricValue(metrics, R"(graspd_inline_hands_total{outcome="refused"})"), 1) << what;
  }
  const CommandResult over = RunCommand({GRASPD_PATH, "--listen", "127.0.0.1:0", "--inline-hand-cache", "4097"});
  EXPECT_EQ(over.exit_code, 2) << over.err;
  EXPECT_NE(over.err.find("--inline-hand-cache"), std::string::npos) << over.err;
}

// --max-memory reaches gRPC's memory quota: a 40 MB request (under --max-message-bytes 64 MiB)
// is reset by the transport (RESOURCE_EXHAUSTED) on a graspd with 16 MiB, and reaches graspd's own
// checks (INVALID_ARGUMENT: the URDF over --max-urdf-bytes) with the default 128 MiB; both serve
// the next call. Out of range is a usage error.
TEST(Graspd, MaxMemoryIsWired) {
  v1::PlanGraspRequest big = PaperRequest();
  big.mutable_hand()->mutable_description()->set_id("big");
  big.mutable_hand()->mutable_description()->set_urdf("<!--" + std::string(40'000'000, 'a') + "-->");
  for (const bool small_quota : {true, false}) {
    std::vector<std::string> flags = {"--max-message-bytes", "67108864"};
    if (small_quota) flags.insert(flags.end(), {"--max-memory", "16"});
    GraspdProcess server(flags);
    ASSERT_TRUE(server.serving()) << server.log();
    client::GraspClient c(server.address());
    v1::PlanGraspResponse response;
    const grpc::Status s = c.PlanGrasp(big, &response);
    if (small_quota) {
      EXPECT_EQ(s.error_code(), StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
    } else {
      EXPECT_EQ(s.error_code(), StatusCode::INVALID_ARGUMENT) << s.error_message();
      EXPECT_NE(s.error_message().find("(graspd --max-urdf-bytes)"), std::string::npos) << s.error_message();
    }
    const grpc::Status next = c.PlanGrasp(PaperRequest(), &response);
    ASSERT_TRUE(next.ok()) << next.error_message();
    EXPECT_EQ(response.status(), v1::PLAN_STATUS_OPTIMAL);
  }
  const CommandResult low = RunCommand({GRASPD_PATH, "--listen", "127.0.0.1:0", "--max-memory", "15"});
  EXPECT_EQ(low.exit_code, 2) << low.err;
  EXPECT_NE(low.err.find("--max-memory"), std::string::npos) << low.err;
}

// --max-connections-per-peer reaches the gate: with 2, a third connection from one host
// (127.0.0.2; all of 127/8 is loopback) is closed as it is accepted, counted and logged, while a
// call from another host (127.0.0.1) is served; out of range is a usage error.
TEST(Graspd, MaxConnectionsPerPeerIsWired) {
  GraspdProcess server({"--max-connections-per-peer", "2"}, /*metrics=*/true);
  ASSERT_TRUE(server.serving()) << server.log();
  auto connect_from = [&](const char* host) {
    const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in source{}, to{};
    source.sin_family = to.sin_family = AF_INET;
    inet_pton(AF_INET, host, &source.sin_addr);
    to.sin_port = htons(static_cast<uint16_t>(server.port()));
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    EXPECT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&source), sizeof source), 0);
    EXPECT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to), 0);
    return fd;
  };
  const int held[2] = {connect_from("127.0.0.2"), connect_from("127.0.0.2")};
  const int third = connect_from("127.0.0.2");
  pollfd p{third, POLLIN, 0};
  ASSERT_EQ(poll(&p, 1, 30000), 1);  // the close arrives (a bound on the wait)
  char byte = 0;
  EXPECT_LE(recv(third, &byte, 1, 0), 0) << "the third connection from one host was kept";
  EXPECT_EQ(MetricValue(ScrapeMetrics(server.metrics_port()), R"(graspd_rejected_requests_total{reason="too_many_from_peer"})"), 1);
  client::GraspClient c(server.address());
  v1::ListHandsResponse hands;
  EXPECT_TRUE(c.ListHands(&hands).ok());
  EXPECT_EQ(MetricValue(ScrapeMetrics(server.metrics_port()), R"(graspd_rejected_requests_total{reason="too_many_from_peer"})"), 1);
  for (int fd : {held[0], held[1], third}) close(fd);
  EXPECT_EQ(server.Stop(SIGTERM, std::chrono::seconds(30)), 0);
  EXPECT_NE(server.log().find("reason=too_many_from_peer"), std::string::npos) << server.log();
  const CommandResult bad = RunCommand({GRASPD_PATH, "--max-connections-per-peer", "-1"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE((bad.out + bad.err).find("--max-connections-per-peer"), std::string::npos) << bad.out << bad.err;
}

// A client that pings an idle connection every 200 ms: a graspd that allows one ping per 10 s
// closes the connection (GOAWAY too_many_pings); one told never to count strikes keeps it.
TEST(Graspd, ClientsThatPingTooOftenAreDisconnected) {
  auto pinging_channel = [](const std::string& address) {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 200);
    args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 1000);
    args.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
    args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
    args.SetInt(GRPC_ARG_HTTP2_MIN_SENT_PING_INTERVAL_WITHOUT_DATA_MS, 100);
    return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
  };
  GraspdProcess strict({"--min-ping-interval", "10", "--max-ping-strikes", "1"});
  GraspdProcess lenient({"--min-ping-interval", "10", "--max-ping-strikes", "0"});
  ASSERT_TRUE(strict.serving()) << strict.log();
  ASSERT_TRUE(lenient.serving()) << lenient.log();
  auto to_strict = pinging_channel(strict.address());
  auto to_lenient = pinging_channel(lenient.address());
  v1::ListHandsResponse hands;
  ASSERT_TRUE(client::GraspClient(to_strict).ListHands(&hands).ok());
  ASSERT_TRUE(client::GraspClient(to_lenient).ListHands(&hands).ok());
  EXPECT_NE(WaitWhileReady(*to_strict, std::chrono::seconds(5)), GRPC_CHANNEL_READY)
      << "graspd --max-ping-strikes 1 kept a connection pinged every 200 ms";
  EXPECT_EQ(WaitWhileReady(*to_lenient, std::chrono::seconds(2)), GRPC_CHANNEL_READY)
      << "graspd --max-ping-strikes 0 closed a connection for its pings";
}

}  // namespace
}  // namespace grasp::testing
