#include "grasp/planner.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <thread>

#include "grasp/builtin_hands.h"
#include "grasp/dexterity.h"
#include "grasp/kinematics.h"
#include "grasp/urdf_loader.h"
#include "sanitized.h"
#include "test_util.h"

namespace grasp {
namespace {

constexpr double kDeg = M_PI / 180.0;

// Every contract an OPTIMAL answer makes: fingertips on contacts, joints in limits, DXT honest.
void ExpectSound(const HandModel& hand, const PlanRequest& request, const PlanResult& r) {
  ASSERT_EQ(r.fingers.size(), request.contacts.size());
  for (size_t k = 0; k < request.contacts.size(); ++k) {
    const int f = hand.FindFinger(request.contacts[k].finger);
    const Eigen::Vector3d tip = r.X_WL * FingertipPosition(hand, f, r.theta);
    EXPECT_LE((tip - request.contacts[k].p_WC).norm(), kContactTolerance) << request.contacts[k].finger;
    EXPECT_LE(r.fingers[k].residual, kContactTolerance);
    EXPECT_TRUE(r.fingers[k].reached);
  }
  for (int i = 0; i < hand.num_joints(); ++i) {
    EXPECT_GE(r.theta[i], hand.joints()[i].lower) << hand.joints()[i].name;
    EXPECT_LE(r.theta[i], hand.joints()[i].upper) << hand.joints()[i].name;
  }
  EXPECT_DOUBLE_EQ(r.dexterity, HandDexterity(hand, r.theta));
  EXPECT_TRUE(r.theta.isApprox(hand.JointPositions(r.q)));
}

// The "Cartesian" hand (test_util.h), whose optimum can be derived by hand: two fingers, each three
// prismatic joints along palm x, y, z with limits ±5 cm, rooted at (∓a, 0, 0). With contacts at (∓b, 0, h)
// and the palm orientation the identity, finger f's joints are d_f = C_f − p − root_f, so
//   d_1 = (a − b − p_x, −p_y, h − p_z),  d_2 = (b − a − p_x, −p_y, h − p_z)
// and DXT = min over joints of 1 − |d|/0.05. The x joints alone fix p_x = 0 and DXT* = 1 − |a − b|/0.05;
// the y and z joints then only need |p_y| ≤ |a − b| and |p_z − h| ≤ |a − b| not to lower it.
PlanRequest CartesianRequest(double b, double h) {
  PlanRequest r;
  r.contacts = {{"left", Eigen::Vector3d(-b, 0, h), {}}, {"right", Eigen::Vector3d(b, 0, h), {}}};
  r.human->X_WH.translation() = Eigen::Vector3d(0.02, -0.03, h + 0.04);  // a start off the optimum
  r.options.scale = 1.0;
  return r;
}

TEST(Planner, PaperScenario) {
  const HandModelPtr hand = MakeBh3Hand();
  const PlanRequest request = testing::PaperScenario();
  const PlanResult r = PlanGrasp(*hand, request);
  EXPECT_EQ(r.status, PlanStatus::kOptimal) << r.message;
  ExpectSound(*hand, request, r);
  // The start is eq. (6)'s O_R⁰ = (47.5, −28, −16.04) mm; its joints are outside their limits.
  EXPECT_TRUE(r.X_WL_initial.translation().isApprox(Eigen::Vector3d(0.0475, -0.028, -0.01604), 1e-12));
  EXPECT_LT(r.initial_dexterity, 0.0);
  EXPECT_GT(r.dexterity, r.initial_dexterity + 0.5);
  EXPECT_GT(r.dexterity, 0.6);
  // The contacts are symmetric about the world y–z plane and so is the hand: so is the optimum.
  EXPECT_NEAR(r.X_WL.translation().x(), 0.0, 1e-6);
  EXPECT_NEAR(r.theta[hand->FindJoint("thumb_lateral")], 0.0, 1e-6);
  EXPECT_NEAR(r.theta[hand->FindJoint("index_lateral")], -r.theta[hand->FindJoint("middle_lateral")], 1e-6);
  EXPECT_DOUBLE_EQ(r.stats.scale, 1.2);
  EXPECT_EQ(r.stats.solver, "interior-point");  // SOLVER_AUTO's fast path, no fallback needed
  // Shown by `ctest -V`, quoted in the README.
  std::cout << "paper scenario: DXT0 " << r.initial_dexterity << " -> DXT* " << r.dexterity << " ("
            << hand->joints()[r.limiting_joint].name << ")\n  O_R0 [mm] "
            << 1e3 * r.X_WL_initial.translation().transpose() << "\n  O_R* [mm] "
            << 1e3 * r.X_WL.translation().transpose() << "\n  theta0 [deg] "
            << r.theta_initial.transpose() / kDeg << "\n  theta* [deg] " << r.theta.transpose() / kDeg
            << "\n";
}

TEST(Planner, PenaltyBaselineOnThePaperScenario) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest request = testing::PaperScenario();
  const PlanResult nlp = PlanGrasp(*hand, request);
  request.options.solver = Solver::kPenalty;
  const PlanResult penalty = PlanGrasp(*hand, request);
  EXPECT_EQ(penalty.stats.solver, "penalty");
  EXPECT_EQ(penalty.stats.starts, 1);
  EXPECT_EQ(penalty.status, PlanStatus::kOptimal) << penalty.message;
  ExpectSound(*hand, request, penalty);
  // The same optimum, found the paper's way (a local method on the palm position alone).
  EXPECT_NEAR(penalty.dexterity, nlp.dexterity, 1e-3);
  EXPECT_LE(penalty.dexterity, nlp.dexterity + 1e-9);
  std::cout << "penalty: DXT* " << penalty.dexterity << " in " << penalty.stats.iterations << " evaluations, "
            << penalty.stats.solve_time.count() / 1e6 << " ms; ipopt: DXT* " << nlp.dexterity << " in "
            << nlp.stats.iterations << " iterations, " << nlp.stats.solve_time.count() / 1e6 << " ms\n";
}

// The fast path (the interior-point method alone, no fallback) against Ipopt on 200 random cases: DXT within 1e-4 of
// Ipopt's or better in ≥ 99.5 %, and never OPTIMAL off a contact or outside the limits.
TEST(Planner, FastPathAgreesWithIpopt) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(5150);
  const int cases = testing::kSanitized ? 10 : 200;  // the same first cases, fewer under a sanitizer
  int agree = 0;
  for (int i = 0; i < cases; ++i) {
    testing::RandomCase c = testing::MakeRandomCase(*hand, rng);
    c.request.options.solver = Solver::kInteriorPoint;
    const PlanResult fast = PlanGrasp(*hand, c.request);
    c.request.options.solver = Solver::kIpopt;
    const PlanResult ipopt = PlanGrasp(*hand, c.request);
    EXPECT_EQ(fast.stats.solver, "interior-point");
    if (fast.status == PlanStatus::kOptimal) ExpectSound(*hand, c.request, fast);
    agree += fast.status == PlanStatus::kOptimal && fast.dexterity >= ipopt.dexterity - 1e-4;
  }
  std::cout << "fast path within 1e-4 of Ipopt or better: " << agree << "/" << cases << "\n";
  EXPECT_GE(agree, cases - 1);
}

// Warm starts: contacts moving 1 mm per frame, each plan started from the previous answer.
TEST(Planner, WarmStartFollowsMovingContacts) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest request = testing::PaperScenario();
  PlanResult previous = PlanGrasp(*hand, request);
  ASSERT_EQ(previous.status, PlanStatus::kOptimal);
  int warm_only = 0;
  for (int frame = 0; frame < 30; ++frame) {
    for (ContactPoint& c : request.contacts) c.p_WC += Eigen::Vector3d(0.001, 0.0005, 0.0);
    request.human->X_WH.translation() += Eigen::Vector3d(0.001, 0.0005, 0.0);
    request.options.warm_start = WarmStart{previous.X_WL.translation(), previous.q, previous.X_WL.linear()};
    const PlanResult r = PlanGrasp(*hand, request);
    ASSERT_EQ(r.status, PlanStatus::kOptimal) << "frame " << frame << ": " << r.message;
    ExpectSound(*hand, request, r);
    warm_only += r.stats.starts == 1;
    // Continuity, the point of a warm start in teleoperation: small joint steps between frames.
    EXPECT_LT((r.theta - previous.theta).cwiseAbs().maxCoeff(), 0.05) << "frame " << frame;
    previous = r;
  }
  EXPECT_GE(warm_only, 27);  // the warm start alone sufficed in ≥ 90 % of the frames
  request.options.warm_start = WarmStart{Eigen::Vector3d::Zero(), Eigen::VectorXd::Zero(2), std::nullopt};
  EXPECT_THROW((void)PlanGrasp(*hand, request), std::invalid_argument);
}

TEST(Planner, DerivedOptimumOfTheCartesianHand) {
  const double a = 0.03, b = 0.04, h = 0.1;
  const HandModelPtr hand = testing::CartesianHand(a);
  const PlanRequest request = CartesianRequest(b, h);
  for (Solver solver : {Solver::kAuto, Solver::kIpopt, Solver::kSlsqp, Solver::kInteriorPoint, Solver::kPenalty}) {
    PlanRequest req = request;
    req.options.solver = solver;
    const PlanResult r = PlanGrasp(*hand, req);
    EXPECT_EQ(r.status, PlanStatus::kOptimal) << r.message;
    ExpectSound(*hand, req, r);
    EXPECT_NEAR(r.dexterity, 1.0 - std::abs(a - b) / 0.05, 1e-6) << ToString(solver);  // 0.8
    const Eigen::Vector3d p = r.X_WL.translation();
    EXPECT_NEAR(p.x(), 0.0, 1e-6) << ToString(solver);
    EXPECT_LE(std::abs(p.y()), std::abs(a - b) + 1e-6) << ToString(solver);
    EXPECT_LE(std::abs(p.z() - h), std::abs(a - b) + 1e-6) << ToString(solver);
  }
}

TEST(Planner, LimitsViolatedWhenOnlyOutsideTheLimitsReaches) {
  // Contacts 20 cm apart need |d_x| = 0.07 > 0.05 on both fingers: reachable (prismatic joints
  // have no reach limit) but not within limits; the best is the symmetric p_x = 0, DXT = −0.4.
  const HandModelPtr hand = testing::CartesianHand(0.03);
  const PlanResult r = PlanGrasp(*hand, CartesianRequest(0.10, 0.1));
  EXPECT_EQ(r.status, PlanStatus::kLimitsViolated) << r.message;
  EXPECT_NEAR(r.dexterity, -0.4, 1e-6);
  for (const FingerOutcome& f : r.fingers) EXPECT_TRUE(f.reached);
  // The message names the joints outside their limits and by how much (0.07 − 0.05 m).
  EXPECT_NE(r.message.find("outside limits: lx by 0.02 m, rx by 0.02 m;"), std::string::npos) << r.message;
}

TEST(Planner, StraightFingersAreTheUniqueDxtOneOptimum) {
  // Contacts at the tips of the mid-range posture (every joint at 0, straight fingers): DXT = 1 is
  // the largest possible value and only that posture and palm position reach it.
  const HandModelPtr hand = MakeBh3Hand();
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  X_WL.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, -1, 2).normalized()).toRotationMatrix();
  X_WL.translation() = Eigen::Vector3d(0.1, 0.2, -0.05);
  PlanRequest request;
  for (int f = 0; f < 3; ++f)
    request.contacts.push_back(
        {hand->fingers()[f].name, X_WL * FingertipPosition(*hand, f, Eigen::VectorXd::Zero(9)), {}});
  request.human->X_WH = X_WL;
  request.human->X_WH.translation() += Eigen::Vector3d(0.02, -0.01, 0.03);
  request.options.scale = 1.0;
  const PlanResult r = PlanGrasp(*hand, request);
  EXPECT_EQ(r.status, PlanStatus::kOptimal) << r.message;
  ExpectSound(*hand, request, r);
  EXPECT_NEAR(r.dexterity, 1.0, 1e-6);
  EXPECT_LT((r.X_WL.translation() - X_WL.translation()).norm(), 1e-5);
}

// Contacts made from any admissible configuration q ⇒ optimum DXT ≥ DXT(q) (q itself is feasible).
TEST(Planner, InvariantOnRandomReachableCases) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(2024);
  int optimal = 0;
  for (int i = 0; i < 200; ++i) {
    const testing::RandomCase c = testing::MakeRandomCase(*hand, rng);
    const PlanResult r = PlanGrasp(*hand, c.request);
    ASSERT_EQ(r.status, PlanStatus::kOptimal) << "case " << i << ": " << r.message;
    ExpectSound(*hand, c.request, r);
    EXPECT_GE(r.dexterity, c.dexterity - 1e-9) << "case " << i;
    optimal += r.status == PlanStatus::kOptimal;
  }
  EXPECT_EQ(optimal, 200);
}

// Redundant fingers (four joints for a three-dimensional contact) on a real hand: the invariant
// holds on the Allegro hand read from its URDF too.
HandModelPtr AllegroHand() {
  HandDescription d;
  d.id = "allegro";
  d.urdf = testing::ReadFile(testing::SharedPath("hands/allegro_hand/allegro_hand_right.urdf"));
  d.palm_link = "base_link";
  for (const char* tip : {"link_3.0_tip", "link_7.0_tip", "link_11.0_tip", "link_15.0_tip"})
    d.fingers.push_back({tip, tip, Eigen::Vector3d::Zero()});
  return LoadHand(d);
}

TEST(Planner, InvariantOnTheAllegroHand) {
  const HandModelPtr hand = AllegroHand();
  std::mt19937_64 rng(16);
  for (int i = 0; i < 20; ++i) {
    const testing::RandomCase c = testing::MakeRandomCase(*hand, rng);
    const PlanResult r = PlanGrasp(*hand, c.request);
    ASSERT_EQ(r.status, PlanStatus::kOptimal) << "case " << i << ": " << r.message;
    ExpectSound(*hand, c.request, r);
    EXPECT_GE(r.dexterity, c.dexterity - 1e-9) << "case " << i;
  }
}

TEST(Planner, FingersWithoutContactStayAtMidRange) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest request = testing::PaperScenario();
  request.contacts.erase(request.contacts.begin() + 1);  // thumb and index only
  const PlanResult r = PlanGrasp(*hand, request);
  EXPECT_EQ(r.status, PlanStatus::kOptimal) << r.message;
  ExpectSound(*hand, request, r);
  ASSERT_EQ(r.fingers.size(), 2u);
  for (const char* j : {"middle_lateral", "middle_flex1", "middle_flex2"})
    EXPECT_DOUBLE_EQ(r.theta[hand->FindJoint(j)], 0.0) << j;
}

TEST(Planner, SameInputSameAnswer) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(5);
  const testing::RandomCase c = testing::MakeRandomCase(*hand, rng);
  const PlanResult a = PlanGrasp(*hand, c.request);
  const PlanResult b = PlanGrasp(*hand, c.request);
  EXPECT_EQ(a.q, b.q);
  EXPECT_EQ(a.X_WL.matrix(), b.X_WL.matrix());
  EXPECT_EQ(a.dexterity, b.dexterity);
  EXPECT_EQ(a.stats.iterations, b.stats.iterations);
}

// Ipopt 3.11.9 + MUMPS crashes on concurrent solves; the planner must make this safe.
TEST(Planner, EightThreadsAgreeWithSequentialAnswers) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(8);
  std::vector<PlanRequest> requests;
  const int cases = testing::kSanitized ? 4 : 16, num_threads = testing::kSanitized ? 4 : 8;
  for (int i = 0; i < cases; ++i) requests.push_back(testing::MakeRandomCase(*hand, rng).request);
  requests.push_back(testing::PaperScenario());
  // Mostly the fast path (no lock), some penalty, some Ipopt (serialised inside the library).
  for (size_t i = 0; i < requests.size(); i += 3) requests[i].options.solver = Solver::kPenalty;
  for (size_t i = 1; i < requests.size(); i += 6) requests[i].options.solver = Solver::kIpopt;
  std::vector<PlanResult> sequential;
  for (const PlanRequest& r : requests) sequential.push_back(PlanGrasp(*hand, r));

  std::vector<std::vector<PlanResult>> parallel(num_threads);
  std::vector<std::thread> threads;
  for (int t = 0; t < num_threads; ++t) {
    threads.emplace_back([&, t] {
      for (size_t i = 0; i < requests.size(); ++i) {
        const size_t k = (i + static_cast<size_t>(t) * 5) % requests.size();  // different orders
        parallel[t].push_back(PlanGrasp(*hand, requests[k]));
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (int t = 0; t < num_threads; ++t) {
    for (size_t i = 0; i < requests.size(); ++i) {
      const size_t k = (i + static_cast<size_t>(t) * 5) % requests.size();
      EXPECT_EQ(parallel[t][i].q, sequential[k].q) << "thread " << t << " request " << k;
      EXPECT_EQ(parallel[t][i].X_WL.matrix(), sequential[k].X_WL.matrix());
      EXPECT_EQ(parallel[t][i].status, sequential[k].status);
    }
  }
}

TEST(Planner, StopTokenSetBeforeTheCallSolvesNothing) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest request = testing::PaperScenario();
  StopToken stop;
  stop.RequestStop();
  request.options.stop = &stop;
  const PlanResult r = PlanGrasp(*hand, request);
  EXPECT_EQ(r.termination, Termination::kCancelled);
  EXPECT_EQ(r.stats.starts, 0);
  EXPECT_NE(r.status, PlanStatus::kOptimal);
}

// A stop token that, at its 50th poll, holds the solving thread until another thread has asked it
// to stop: the request comes from that other thread, and the solve is known to be under way when
// it does (no sleep decides which comes first).
class HandshakeStop final : public StopToken {
 public:
  [[nodiscard]] bool StopRequested() const override {
    if (++polls_ == 50) {
      std::unique_lock<std::mutex> lock(mutex_);
      reached_ = true;
      changed_.notify_all();
      // Bounded: a stopper that never comes fails the test below instead of hanging it.
      changed_.wait_for(lock, std::chrono::seconds(60), [&] { return StopToken::StopRequested(); });
    }
    return StopToken::StopRequested();
  }
  // From the other thread: waits until the solve reaches its 50th poll, then asks it to stop.
  bool StopOnceUnderWay() {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!changed_.wait_for(lock, std::chrono::seconds(60), [&] { return reached_; })) return false;
    RequestStop();
    changed_.notify_all();
    return true;
  }

 private:
  mutable std::atomic<int> polls_{0};
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  mutable bool reached_ = false;
};

TEST(Planner, StopTokenFromAnotherThreadStopsTheSolve) {
  const HandModelPtr hand = MakeBh3Hand();
  for (Solver solver : {Solver::kIpopt, Solver::kSlsqp, Solver::kInteriorPoint, Solver::kPenalty}) {
    PlanRequest request = testing::PaperScenario();
    request.options.solver = solver;
    request.options.num_starts = 1000;  // the stop comes within the first starts' 50 polls
    HandshakeStop stop;
    request.options.stop = &stop;
    bool stopped = false;
    std::thread stopper([&] { stopped = stop.StopOnceUnderWay(); });
    const PlanResult r = PlanGrasp(*hand, request);
    stopper.join();
    EXPECT_TRUE(stopped) << ToString(solver) << ": the solve never reached its 50th poll";
    EXPECT_EQ(r.termination, Termination::kCancelled) << ToString(solver);
    EXPECT_LT(r.stats.starts, 1000);
  }
}

// The time budget ends the search with the best answer so far. The budget is ten times what one
// start took in this process, so about ten of the 1,000 starts fit whatever the machine's speed
// (the clock is in the test only as that ratio); a deadline already past stops it before any.
TEST(Planner, TimeBudgetEndsTheSolveWithTheBestAnswerSoFar) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest one = testing::PaperScenario();
  one.options.num_starts = 1;
  const PlanResult first = PlanGrasp(*hand, one);
  ASSERT_EQ(first.stats.starts, 1);
  PlanRequest request = testing::PaperScenario();
  request.options.num_starts = 1000;
  request.options.time_budget =
      std::max<std::chrono::nanoseconds>(10 * first.stats.solve_time, std::chrono::milliseconds(1));
  const PlanResult r = PlanGrasp(*hand, request);
  EXPECT_EQ(r.termination, Termination::kTimeBudget);
  EXPECT_LT(r.stats.starts, 1000);
  EXPECT_GE(r.stats.starts, 1);
  ExpectSound(*hand, request, r);  // the first start finished: a sound answer

  request.options.deadline = std::chrono::steady_clock::now() - std::chrono::seconds(1);
  const PlanResult late = PlanGrasp(*hand, request);
  EXPECT_EQ(late.termination, Termination::kTimeBudget);
  EXPECT_EQ(late.stats.starts, 0);
}

// Ipopt reads "ipopt.opt" from the current directory unless told otherwise; the planner must not,
// or a stray file could change every answer. (ctest runs each test in its own process, so this
// one is the first to touch Ipopt in its process.)
TEST(Planner, IgnoresAnIpoptOptionsFileInTheWorkingDirectory) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("grasp-opt-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "ipopt.opt") << "max_iter 1\n";
  const std::filesystem::path previous = std::filesystem::current_path();
  std::filesystem::current_path(dir);
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest request = testing::PaperScenario();
  request.options.num_starts = 1;
  const PlanResult r = PlanGrasp(*hand, request);
  std::filesystem::current_path(previous);
  std::filesystem::remove_all(dir);
  EXPECT_EQ(r.status, PlanStatus::kOptimal) << r.message;
  EXPECT_GT(r.stats.iterations, 1);
}

TEST(Planner, UnreachableContactsAreAnOutcomeNotAnError) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest request = testing::PaperScenario();
  request.contacts[0].p_WC = Eigen::Vector3d(0.0, -1.0, 0.04);  // thumb contact 1 m away
  const PlanResult r = PlanGrasp(*hand, request);
  EXPECT_EQ(r.status, PlanStatus::kUnreachable) << r.message;
  double worst = 0.0;
  for (const FingerOutcome& f : r.fingers) worst = std::max(worst, f.residual);
  EXPECT_GT(worst, 0.5);
  EXPECT_NE(r.message.find("not reached: thumb by"), std::string::npos) << r.message;
  // The fault is the thumb's alone: the other two fingers are on their contacts.
  EXPECT_FALSE(r.fingers[0].reached);
  EXPECT_TRUE(r.fingers[1].reached) << r.message;
  EXPECT_TRUE(r.fingers[2].reached) << r.message;
  // The thumb's residual is the distance to its closest fingertip point, reported as p_WT.
  EXPECT_NEAR((r.fingers[0].p_WT - request.contacts[0].p_WC).norm(), r.fingers[0].residual, 1e-12);
}

TEST(Planner, RejectsMalformedRequests) {
  const HandModelPtr hand = MakeBh3Hand();
  auto expect = [&](const PlanRequest& request, const std::string& fragment) {
    try {
      (void)PlanGrasp(*hand, request);
      FAIL() << "expected std::invalid_argument containing '" << fragment << "'";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  PlanRequest r = testing::PaperScenario();
  r.contacts[1].finger = "ring";
  expect(r, "contacts[1].finger: unknown finger 'ring' (hand 'bh3' has thumb, index, middle)");
  r = testing::PaperScenario();
  r.contacts[2].finger = "thumb";
  expect(r, "contacts[2].finger: finger 'thumb' has two contacts");
  r = testing::PaperScenario();
  r.contacts[0].p_WC.z() = NAN;
  expect(r, "contacts[0].position.z: not finite");
  r = testing::PaperScenario();
  r.contacts.clear();
  expect(r, "contacts: expected at least one contact");
  r = testing::PaperScenario();
  r.options.scale = 0.0;
  r.human->finger_length = 0.0;
  expect(r, "human.finger_length");
  r = testing::PaperScenario();
  r.human->X_WH.linear() *= 2.0;
  expect(r, "human.palm_pose.orientation");
  r = testing::PaperScenario();
  r.options.time_budget = std::chrono::nanoseconds(-5);
  expect(r, "options.time_budget");
  r = testing::PaperScenario();
  r.human.reset();
  r.options.scale = 0.0;  // a scale without a human hand is refused first
  r.options.solver = Solver::kPenalty;
  expect(r, "options.solver: the penalty baseline needs the human hand");
}

// An arm planner's request on the paper's contacts: no human hand, so the start is fitted to the
// contacts and the orientation is free. The answer is on every contact within limits, and at least
// as dexterous as the teleoperation answers with the paper's human palm, FIXED and FREE (3 rad).
TEST(Planner, WithoutAHumanHandTheOrientationIsSearched) {
  const HandModelPtr model = MakeBh3Hand();
  PlanRequest r = testing::PaperScenario();
  r.human.reset();
  r.options.scale = 0.0;
  const PlanResult arm = PlanGrasp(*model, r);
  std::cout << "no human hand: " << arm.message << "\n";
  ASSERT_EQ(arm.status, PlanStatus::kOptimal) << arm.message;
  for (const FingerOutcome& f : arm.fingers) EXPECT_TRUE(f.reached) << f.name;
  EXPECT_TRUE(WithinLimits(*model, arm.theta));
  EXPECT_NE(arm.message.find("no human hand"), std::string::npos);
  PlanRequest fixed = testing::PaperScenario();
  PlanRequest free = fixed;
  free.options.orientation = Orientation::kFree;
  free.options.max_orientation_change = kMaxOrientationChange;
  const PlanResult a = PlanGrasp(*model, fixed), b = PlanGrasp(*model, free);
  std::cout << "FIXED " << a.dexterity << ", FREE " << b.dexterity << ", no human " << arm.dexterity << "\n";
  EXPECT_GE(arm.dexterity, a.dexterity - 1e-6);
  EXPECT_GE(arm.dexterity, b.dexterity - 1e-3);
  // The same request twice: the same answer (the fitted starts are seeded).
  EXPECT_EQ(PlanGrasp(*model, r).dexterity, arm.dexterity);
}

}  // namespace
}  // namespace grasp

namespace grasp {
namespace {

// A step bound about the warm start: answers stay within it, and a jump the bound cannot follow
// is reported as unreachable (with the closest posture within the bound), on every NLP back end.
TEST(Planner, MaxJointStepBoundsTheMotionFromTheWarmStart) {
  const HandModelPtr hand = MakeBh3Hand();
  for (Solver solver : {Solver::kAuto, Solver::kIpopt, Solver::kSlsqp}) {
    PlanRequest request = testing::PaperScenario();
    request.options.solver = solver;
    const PlanResult first = PlanGrasp(*hand, request);
    ASSERT_EQ(first.status, PlanStatus::kOptimal);
    request.options.warm_start = WarmStart{first.X_WL.translation(), first.q, first.X_WL.linear()};
    request.options.max_joint_step = 0.05;
    for (ContactPoint& c : request.contacts) c.p_WC += Eigen::Vector3d(0.002, 0.0, 0.0);
    request.human->X_WH.translation() += Eigen::Vector3d(0.002, 0.0, 0.0);
    const PlanResult near = PlanGrasp(*hand, request);
    EXPECT_EQ(near.status, PlanStatus::kOptimal) << ToString(solver) << ": " << near.message;
    EXPECT_LE((near.q - first.q).cwiseAbs().maxCoeff(), 0.05 + 1e-9) << ToString(solver);
    ExpectSound(*hand, request, near);

    request.options.max_joint_step = 0.01;
    request.contacts[0].p_WC += Eigen::Vector3d(0.0, 0.03, -0.02);  // the thumb's contact jumps
    const PlanResult far = PlanGrasp(*hand, request);
    EXPECT_EQ(far.status, PlanStatus::kUnreachable) << ToString(solver) << ": " << far.message;
    EXPECT_LE((far.q - first.q).cwiseAbs().maxCoeff(), 0.01 + 1e-9) << ToString(solver);
    EXPECT_NE(far.message.find("thumb"), std::string::npos) << far.message;
  }
  PlanRequest bad = testing::PaperScenario();
  bad.options.max_joint_step = -1.0;
  EXPECT_THROW((void)PlanGrasp(*hand, bad), std::invalid_argument);
}

}  // namespace
}  // namespace grasp

namespace grasp {
namespace {

double AngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(Eigen::Matrix3d(a.transpose() * b)).angle();
}

PlanRequest Free(PlanRequest request, double bound) {
  request.options.orientation = Orientation::kFree;
  request.options.max_orientation_change = bound;
  return request;
}

// The free answer: sound, turned no more than the bound from the human palm (the fixed answer's
// orientation), and never less dexterous than the fixed answer to the same request.
void ExpectFreeNoWorse(const HandModel& hand, const PlanRequest& request, double bound, const std::string& what,
                       double* gain = nullptr) {
  const PlanResult fixed = PlanGrasp(hand, request);
  const PlanResult free = PlanGrasp(hand, Free(request, bound));
  ASSERT_EQ(fixed.status, PlanStatus::kOptimal) << what << ": " << fixed.message;
  ASSERT_EQ(free.status, PlanStatus::kOptimal) << what << ": " << free.message;
  ExpectSound(hand, request, free);
  EXPECT_GE(free.dexterity, fixed.dexterity - 1e-12) << what;
  EXPECT_LE(free.orientation_change, bound + 1e-9) << what;
  EXPECT_NEAR(free.orientation_change, AngleBetween(fixed.X_WL.linear(), free.X_WL.linear()), 1e-9) << what;
  EXPECT_TRUE(free.X_WL_initial.isApprox(fixed.X_WL_initial, 1e-15)) << what;
  if (gain != nullptr) *gain = free.dexterity - fixed.dexterity;
}

TEST(Planner, FreeOrientationOnThePaperScenario) {
  const HandModelPtr hand = MakeBh3Hand();
  const PlanRequest request = testing::PaperScenario();
  const PlanResult fixed = PlanGrasp(*hand, request);
  for (const double bound : {0.05, 0.2, 0.5}) {
    const PlanResult free = PlanGrasp(*hand, Free(request, bound));
    EXPECT_EQ(free.status, PlanStatus::kOptimal) << free.message;
    ExpectSound(*hand, request, free);
    // Turning the palm a little already lets the hand take a strictly more dexterous posture.
    EXPECT_GT(free.dexterity, fixed.dexterity + 1e-3) << bound;
    EXPECT_LE(free.orientation_change, bound + 1e-9);
    std::cout << "paper scenario, free within " << bound << " rad: DXT " << fixed.dexterity << " ("
              << hand->joints()[fixed.limiting_joint].name << ") -> " << free.dexterity << " ("
              << hand->joints()[free.limiting_joint].name << "), palm turned " << free.orientation_change
              << " rad (" << free.stats.starts << " starts, " << free.stats.solver << ")\n  theta* [deg] "
              << free.theta.transpose() / kDeg << "\n";
  }
}

TEST(Planner, FreeOrientationIsNeverWorseThanFixed) {
  for (const char* id : {"bh3", "allegro"}) {
    const HandModelPtr hand = std::string(id) == "bh3" ? MakeBh3Hand() : AllegroHand();
    std::mt19937_64 rng(id[0] == 'b' ? 77 : 78);
    for (int i = 0; i < 15; ++i) {
      const testing::RandomCase c = testing::MakeRandomCase(*hand, rng);
      ExpectFreeNoWorse(*hand, c.request, 0.3, std::string(id) + " case " + std::to_string(i));
    }
  }
  // Every NLP back end.
  const HandModelPtr hand = MakeBh3Hand();
  for (const Solver solver : {Solver::kIpopt, Solver::kSlsqp, Solver::kInteriorPoint}) {
    PlanRequest request = testing::PaperScenario();
    request.options.solver = solver;
    ExpectFreeNoWorse(*hand, request, 0.3, std::string(ToString(solver)));
  }
}

TEST(Planner, FreeOrientationWithABoundOfZeroIsFixed) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(79);
  std::vector<PlanRequest> requests = {testing::PaperScenario()};
  for (int i = 0; i < 5; ++i) requests.push_back(testing::MakeRandomCase(*hand, rng).request);
  for (const PlanRequest& request : requests) {
    const PlanResult fixed = PlanGrasp(*hand, request);
    const PlanResult zero = PlanGrasp(*hand, Free(request, 0.0));
    EXPECT_EQ(zero.status, fixed.status);
    EXPECT_TRUE(zero.X_WL.isApprox(fixed.X_WL, 0.0));
    EXPECT_EQ(zero.q, fixed.q);
    EXPECT_EQ(zero.dexterity, fixed.dexterity);
    EXPECT_EQ(zero.orientation_change, 0.0);
    // And the free optimum tends to the fixed one as the bound goes to 0.
    const PlanResult tiny = PlanGrasp(*hand, Free(request, 1e-6));
    EXPECT_EQ(tiny.status, PlanStatus::kOptimal) << tiny.message;
    EXPECT_LE(tiny.orientation_change, 1e-6 + 1e-12);
    EXPECT_GE(tiny.dexterity, fixed.dexterity - 1e-12);
    EXPECT_LT(tiny.dexterity, fixed.dexterity + 1e-4);
  }
}

// A stream's next frame warm-starts from the previous free answer, its orientation included: the
// warm start alone answers, turned from the human palm as the previous answer was.
TEST(Planner, FreeOrientationWarmStartKeepsTheAnswersOrientation) {
  const HandModelPtr hand = MakeBh3Hand();
  const PlanRequest request = Free(testing::PaperScenario(), 0.3);
  const PlanResult first = PlanGrasp(*hand, request);
  ASSERT_EQ(first.status, PlanStatus::kOptimal);
  ASSERT_GT(first.orientation_change, 0.01);
  PlanRequest next = request;
  for (ContactPoint& c : next.contacts) c.p_WC += Eigen::Vector3d(0.001, 0.0, 0.0);
  next.human->X_WH.translation() += Eigen::Vector3d(0.001, 0.0, 0.0);
  next.options.warm_start = WarmStart{first.X_WL.translation(), first.q, first.X_WL.linear()};
  const PlanResult warm = PlanGrasp(*hand, next);
  EXPECT_EQ(warm.status, PlanStatus::kOptimal) << warm.message;
  ExpectSound(*hand, next, warm);
  EXPECT_EQ(warm.stats.starts, 1);
  EXPECT_NEAR(warm.dexterity, first.dexterity, 1e-6);  // a translation of the whole grasp
  // The previous answer's orientation, not the human palm's: far nearer the first than the first is
  // to the human palm. Not to the last digit: the optimum fixes DXT far more tightly than the
  // orientation that attains it (the two answers were 2.5e-5 rad apart in the GCC build, 5.7e-4 rad
  // in the Clang build, with DXT equal to 1e-6).
  EXPECT_LT(AngleBetween(warm.X_WL.linear(), first.X_WL.linear()), 0.1 * first.orientation_change);
}

// A warm start turned beyond the bound (twice the bound, about each axis): the answer is within the
// bound and as good as the cold one. (GraspProblem.RotationParameterIsAMinimalParametrisationAboutTheReference checks that such a start is
// packed strictly inside the bound.)
TEST(Planner, FreeOrientationWarmStartBeyondTheBoundStillFindsTheOptimum) {
  const HandModelPtr hand = MakeBh3Hand();
  for (const double bound : {0.3, 0.6}) {
    const PlanRequest request = Free(testing::PaperScenario(), bound);
    const PlanResult cold = PlanGrasp(*hand, request);
    ASSERT_EQ(cold.status, PlanStatus::kOptimal) << cold.message;
    for (int a = 0; a < 3; ++a) {
      const Eigen::Vector3d axis = Eigen::Vector3d::Unit(a);
      PlanRequest warm = request;
      const Eigen::Matrix3d R_far =
          cold.X_WL_initial.linear() * Eigen::AngleAxisd(2.0 * bound, axis).toRotationMatrix();
      warm.options.warm_start = WarmStart{cold.X_WL.translation(), cold.q, R_far};
      const PlanResult r = PlanGrasp(*hand, warm);
      EXPECT_EQ(r.status, PlanStatus::kOptimal) << r.message;
      EXPECT_LE(r.orientation_change, bound + 1e-9);
      EXPECT_GE(r.dexterity, cold.dexterity - 1e-6)
          << "bound " << bound << ", warm start turned 2 x bound about " << axis.transpose() << ": "
          << r.message << " (cold: " << cold.message << ")";
    }
  }
}

TEST(Planner, FreeOrientationRejectsABadBoundAndThePenaltyBaseline) {
  const HandModelPtr hand = MakeBh3Hand();
  const auto message = [&](const PlanRequest& r) { return testing::PlanError(*hand, r); };
  for (const double bad : {-0.1, 3.1}) {
    const std::string m = message(Free(testing::PaperScenario(), bad));
    EXPECT_NE(m.find("options.max_orientation_change: expected 0 to 3 rad"), std::string::npos) << m;
  }
  for (const double bad : {std::nan(""), double{INFINITY}})
    EXPECT_EQ(message(Free(testing::PaperScenario(), bad)), "options.max_orientation_change: not finite");
  PlanRequest penalty = Free(testing::PaperScenario(), 0.2);
  penalty.options.solver = Solver::kPenalty;
  const std::string m = message(penalty);
  EXPECT_NE(m.find("options.orientation_mode: a free orientation needs an NLP solver"), std::string::npos) << m;
}

}  // namespace
}  // namespace grasp
