#include "grasp/urdf_loader.h"

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <mutex>
#include <optional>
#include <sstream>
#include <string_view>
#include <unordered_map>
#include <unordered_set>

#include "check.h"

namespace grasp {
namespace {

// urdfdom reports parse errors through console_bridge, by default on stderr. This handler keeps the
// errors of the calling thread instead of printing them (nothing from a request reaches the
// server's stderr), so that they end up in the exception message; lower levels are dropped.
class CapturingOutputHandler final : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    std::string& buffer = Buffer();
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_ERROR && buffer.size() < kMaxCaptured) {
      if (!buffer.empty()) buffer += "; ";
      buffer.append(text, 0, kMaxCaptured - buffer.size());
    }
  }
  static std::string& Buffer() {
    thread_local std::string buffer;
    return buffer;
  }

 private:
  static constexpr size_t kMaxCaptured = 2000;  // the messages quote the input
};

// A name from the input, quoted and shortened for a message.
std::string Quoted(std::string_view name) {
  constexpr size_t kMax = 80;
  return "'" + std::string(name.substr(0, kMax)) + (name.size() > kMax ? "...'" : "'");
}

// ---------------------------------------------------------------------------------------------
// The pre-scan. TinyXML 2.6.2 (what Debian 12's urdfdom 3.0.1 links; not tinyxml2) parses by
// recursion, one level per nested element, and takes time quadratic in the depth (100,000 levels
// did not finish in 20 s); it looks attributes up by linear search. About DTDs and entities it
// knows nothing: "<!DOCTYPE" (and any "<!" but comments and CDATA) is an unknown node skipped up to
// the first '>', so an internal subset turns into garbage and a SYSTEM id is never fetched; only
// &amp; &lt; &gt; &quot; &apos; and &#...; are expanded, any other &name; stays as it is. (tinyxml2
// 9 does the same with DTDs and entities.) So no entity expansion can happen, but DOCTYPE and
// ENTITY are rejected here anyway, with a clear message, rather than half-parsed.
//
// The scan below reads the text in one pass without recursion, with a grammar that is a subset of
// what TinyXML accepts and on which both split the text the same way: wherever TinyXML would skip
// text that the scan treats as markup, or the reverse, the scan rejects (unquoted attribute
// values, "<!" other than comments and CDATA, odd XML declarations, byte sequences that are not
// UTF-8, which TinyXML's UTF-8 reader would step over a quote or the terminating NUL with). So the
// depth it measures is the depth TinyXML will recurse to. On the way it collects the robot's links
// and joints, raw (entities not expanded: a name spelt two ways is reported missing, never missed).

struct RawJoint {
  std::string_view name, parent, child;
  bool has_parent = false, has_child = false;  // urdfdom reads the first <parent> and <child> only
};

struct UrdfOutline {
  bool robot = false;  // the root element is <robot>
  std::vector<std::string_view> links;
  std::vector<RawJoint> joints;
};

class UrdfScanner {
 public:
  explicit UrdfScanner(std::string_view text) : s_(text) {}

  UrdfOutline Scan() {
    CheckBytes();
    if (s_.substr(0, 3) == "\xEF\xBB\xBF") i_ = 3;  // a UTF-8 byte order mark
    bool root_seen = false;
    while (true) {
      if (stack_.empty()) {
        while (i_ < s_.size() && IsSpace(s_[i_])) ++i_;
        if (i_ == s_.size()) break;
        Expect(s_[i_] == '<', "text outside the root element");
      } else {
        const size_t lt = s_.find('<', i_);
        if (lt == std::string_view::npos)
          Fail("element <" + std::string(stack_.back().name) + "> is not closed");
        CheckNoPercent(i_, lt);
        i_ = lt;
      }
      if (StartsWith("<!--")) {
        Skip(4, "-->", "a comment is not closed");
      } else if (StartsWith("<![CDATA[")) {
        Expect(!stack_.empty(), "CDATA outside the root element");
        const size_t begin = i_;
        Skip(9, "]]>", "a CDATA section is not closed");
        CheckNoPercent(begin, i_);
      } else if (StartsWith("<!")) {
        const bool doctype = StartsWith("<!DOCTYPE"), entity = StartsWith("<!ENTITY");
        GRASP_CHECK_ARG(false, "urdf: rejected: " << (doctype  ? "a DOCTYPE declaration"
                                                      : entity ? "an ENTITY declaration"
                                                               : "a <! declaration")
                                                  << " at byte " << i_
                                                  << "; DTDs and entities are not accepted");
      } else if (StartsWith("<?")) {
        ProcessingInstruction();
      } else if (StartsWith("</")) {
        EndTag();
      } else {
        Expect(i_ + 1 < s_.size() && IsNameStart(s_[i_ + 1]), "'<' not followed by an element name");
        Expect(stack_.size() > 0 || !root_seen, "a second root element");
        root_seen = true;
        StartTag();
      }
    }
    Expect(root_seen, "no root element");
    return std::move(outline_);
  }

 private:
  enum class Kind { kOther, kRobot, kLink, kJoint };
  struct Open {
    std::string_view name;
    Kind kind;
  };

  static bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
  // TinyXML's name characters, less DEL (which it takes as a letter; here it is rejected).
  static bool IsNameStart(char c) {
    const auto u = static_cast<unsigned char>(c);
    return (u >= 'a' && u <= 'z') || (u >= 'A' && u <= 'Z') || u == '_' || u >= 0x80;
  }
  static bool IsNameChar(char c) {
    return IsNameStart(c) || (c >= '0' && c <= '9') || c == '-' || c == '.' || c == ':';
  }

  [[noreturn]] void Fail(const std::string& what) const {
    throw std::invalid_argument("urdf: malformed: " + what + " (at byte " + std::to_string(i_) + ")");
  }
  void Expect(bool cond, const char* what) const {
    if (!cond) Fail(what);
  }
  bool StartsWith(std::string_view prefix) const { return s_.substr(i_, prefix.size()) == prefix; }
  void SkipSpace() {
    while (i_ < s_.size() && IsSpace(s_[i_])) ++i_;
  }
  // Moves past `end`, searched from `skip` bytes on.
  void Skip(size_t skip, std::string_view end, const char* unclosed) {
    const size_t at = s_.find(end, i_ + skip);
    Expect(at != std::string_view::npos, unclosed);
    i_ = at + end.size();
  }
  std::string_view Name() {
    const size_t begin = i_;
    Expect(i_ < s_.size() && IsNameStart(s_[i_]), "expected a name");
    while (i_ < s_.size() && IsNameChar(s_[i_])) ++i_;
    return s_.substr(begin, i_ - begin);
  }

  // Size, NUL bytes and UTF-8: TinyXML reads a lead byte and its continuation bytes as one
  // character, whatever they are, so a broken sequence could hide a quote or the end of the text.
  void CheckBytes() {
    GRASP_CHECK_ARG(s_.size() <= kMaxUrdfBytes,
                    "urdf: too large: " << s_.size() << " bytes, the limit is " << kMaxUrdfBytes);
    for (size_t k = 0; k < s_.size();) {
      const auto u = static_cast<unsigned char>(s_[k]);
      i_ = k;
      if (u == 0) Fail("a NUL byte");
      const int length = u < 0x80                 ? 1
                         : u >= 0xC2 && u <= 0xDF ? 2
                         : u >= 0xE0 && u <= 0xEF ? 3
                         : u >= 0xF0 && u <= 0xF4 ? 4
                                                  : 0;
      if (length == 0 || k + length > s_.size()) Fail("not valid UTF-8");
      for (int c = 1; c < length; ++c) {
        if ((static_cast<unsigned char>(s_[k + c]) & 0xC0) != 0x80) Fail("not valid UTF-8");
      }
      k += length;
    }
    i_ = 0;
  }

  // urdfdom 3.0.1 passes some error texts that quote attribute values to printf as the format
  // ("%n" aborts, "%s" and "%p" read the stack). Text the parser keeps must have no '%', neither
  // written out nor as a character reference, which TinyXML decodes after this scan ("&#37;",
  // "&#x25;", "&#0037;", ...). Every numeric reference in kept text is therefore decoded here, as
  // leniently as any parser might (decimal or hex, 'x' or 'X', leading zeros), and refused if it
  // is '%', a control character, not well-formed, or out of Unicode's range. Named entities
  // (&amp; ...) expand to one of & < > " ' and are not decoded again, so they cannot make a '%'.
  void CheckNoPercent(size_t begin, size_t end) const {
    const size_t at = s_.substr(0, end).find('%', begin);
    GRASP_CHECK_ARG(at == std::string_view::npos,
                    "urdf: rejected: '%' at byte " << at << "; it is accepted in comments only");
    for (size_t ref = s_.substr(0, end).find("&#", begin); ref != std::string_view::npos;
         ref = s_.substr(0, end).find("&#", ref + 2)) {
      CheckCharacterReference(ref, end);
    }
  }

  void CheckCharacterReference(size_t at, size_t end) const {
    size_t k = at + 2;
    const bool hex = k < end && (s_[k] == 'x' || s_[k] == 'X');
    if (hex) ++k;
    const size_t digits_begin = k;
    std::uint32_t value = 0;
    for (; k < end && k - digits_begin < 16; ++k) {
      const auto c = static_cast<unsigned char>(s_[k]);
      int digit = -1;
      if (c >= '0' && c <= '9') digit = c - '0';
      if (hex && c >= 'a' && c <= 'f') digit = c - 'a' + 10;
      if (hex && c >= 'A' && c <= 'F') digit = c - 'A' + 10;
      if (digit < 0) break;
      value = std::min<std::uint32_t>(value * (hex ? 16 : 10) + static_cast<std::uint32_t>(digit), 0x7FFFFFFF);
    }
    const bool well_formed = k > digits_begin && k < end && s_[k] == ';';
    GRASP_CHECK_ARG(well_formed, "urdf: rejected: a malformed character reference at byte " << at);
    GRASP_CHECK_ARG(value != '%', "urdf: rejected: a character reference to '%' at byte "
                                      << at << "; '%' is accepted in comments only");
    GRASP_CHECK_ARG(value >= 0x20 || value == '\t' || value == '\n' || value == '\r',
                    "urdf: rejected: a character reference to control character " << value << " at byte " << at);
    GRASP_CHECK_ARG(value <= 0x10FFFF && value != 0x7F,
                    "urdf: rejected: a character reference out of range at byte " << at);
  }

  // "<?xml ...?>" in a form TinyXML reads the same way (its declaration parser reads quoted
  // values after version, encoding and standalone only, and steps over other words): name="value"
  // pairs with plain values. Any other "<?" is skipped up to the first '>', as TinyXML does.
  void ProcessingInstruction() {
    const std::string_view head = s_.substr(i_, 5);
    const bool declaration =
        head.size() == 5 && std::equal(head.begin(), head.end(), "<?xml", [](char a, char b) {
          return std::tolower(static_cast<unsigned char>(a)) == b;
        });
    if (!declaration) {
      Skip(2, ">", "a processing instruction is not closed");
      return;
    }
    i_ += 5;
    while (true) {
      SkipSpace();
      if (StartsWith("?>")) break;
      Name();
      SkipSpace();
      Expect(i_ < s_.size() && s_[i_] == '=', "expected '=' in the XML declaration");
      ++i_;
      SkipSpace();
      Expect(i_ < s_.size() && (s_[i_] == '"' || s_[i_] == '\''),
             "expected a quoted value in the XML declaration");
      const char quote = s_[i_++];
      while (i_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[i_])) || s_[i_] == '.' ||
                                s_[i_] == '-' || s_[i_] == '_')) {
        ++i_;
      }
      Expect(i_ < s_.size() && s_[i_] == quote, "expected a plain value in the XML declaration");
      ++i_;
    }
    i_ += 2;
  }

  void StartTag() {
    ++i_;  // '<'
    const std::string_view name = Name();
    Kind kind = Kind::kOther;
    if (stack_.empty()) {
      if (name == "robot") kind = Kind::kRobot;
      outline_.robot = kind == Kind::kRobot;
    } else if (stack_.size() == 1 && stack_.back().kind == Kind::kRobot) {
      if (name == "link") kind = Kind::kLink;
      if (name == "joint") kind = Kind::kJoint;
    }
    GRASP_CHECK_ARG(
        static_cast<int>(stack_.size()) < kMaxUrdfDepth,
        "urdf: too deep: elements nested more than " << kMaxUrdfDepth << " levels (at byte " << i_ << ")");
    std::vector<std::pair<std::string_view, std::string_view>> attributes;
    while (true) {
      const bool spaced = i_ < s_.size() && IsSpace(s_[i_]);
      SkipSpace();
      if (i_ == s_.size()) Fail("element <" + std::string(name) + "> is not closed");
      if (s_[i_] == '>' || s_[i_] == '/') break;
      Expect(spaced || !attributes.empty(), "expected a space after the element name");
      const std::string_view attribute = Name();
      SkipSpace();
      if (i_ == s_.size() || s_[i_] != '=') Fail("expected '=' after attribute " + Quoted(attribute));
      ++i_;
      SkipSpace();
      if (i_ == s_.size() || (s_[i_] != '"' && s_[i_] != '\'')) {
        Fail("expected a quoted value for attribute " + Quoted(attribute));
      }
      const char quote = s_[i_++];
      const size_t end = s_.find(quote, i_);
      if (end == std::string_view::npos)
        Fail("the value of attribute " + Quoted(attribute) + " is not closed");
      CheckNoPercent(i_, end);
      for (const auto& a : attributes) {
        if (a.first == attribute) Fail("attribute " + Quoted(attribute) + " given twice");
      }
      attributes.emplace_back(attribute, s_.substr(i_, end - i_));
      GRASP_CHECK_ARG(static_cast<int>(attributes.size()) <= kMaxUrdfAttributes,
                      "urdf: too many attributes: more than " << kMaxUrdfAttributes << " on element <" << name
                                                              << "> (at byte " << i_ << ")");
      i_ = end + 1;
    }
    const auto find = [&](std::string_view key) -> const std::string_view* {
      for (const auto& a : attributes) {
        if (a.first == key) return &a.second;
      }
      return nullptr;
    };
    Record(kind, name, find);
    if (s_[i_] == '/') {
      Expect(i_ + 1 < s_.size() && s_[i_ + 1] == '>', "expected '>' after '/'");
      i_ += 2;
    } else {
      ++i_;
      stack_.push_back({name, kind});
    }
  }

  template <typename Find>
  void Record(Kind kind, std::string_view name, const Find& find) {
    if (kind == Kind::kLink) {
      GRASP_CHECK_ARG(static_cast<int>(outline_.links.size()) < kMaxUrdfLinks,
                      "urdf: too many links: more than " << kMaxUrdfLinks);
      const std::string_view* link = find("name");
      GRASP_CHECK_ARG(link != nullptr,
                      "urdf: malformed: <link> number " << outline_.links.size() + 1 << " has no name");
      outline_.links.push_back(*link);
    } else if (kind == Kind::kJoint) {
      GRASP_CHECK_ARG(static_cast<int>(outline_.joints.size()) < kMaxUrdfJoints,
                      "urdf: too many joints: more than " << kMaxUrdfJoints);
      const std::string_view* joint = find("name");
      GRASP_CHECK_ARG(joint != nullptr,
                      "urdf: malformed: <joint> number " << outline_.joints.size() + 1 << " has no name");
      outline_.joints.push_back({*joint, {}, {}});
    } else if (stack_.size() == 2 && stack_.back().kind == Kind::kJoint &&
               (name == "parent" || name == "child")) {
      RawJoint& j = outline_.joints.back();
      bool& has = name == "parent" ? j.has_parent : j.has_child;
      if (!has) {
        has = true;
        const std::string_view* link = find("link");
        if (link != nullptr) (name == "parent" ? j.parent : j.child) = *link;
      }
    }
  }

  void EndTag() {
    i_ += 2;
    Expect(!stack_.empty(), "an end tag outside the root element");
    const size_t begin = i_;
    const std::string_view name = i_ < s_.size() && IsNameStart(s_[i_]) ? Name() : std::string_view();
    if (name != stack_.back().name) {
      Fail("expected </" + std::string(stack_.back().name) + ">, got </" +
           std::string(s_.substr(begin, std::min<size_t>(i_ - begin, 80))));
    }
    SkipSpace();
    if (i_ == s_.size() || s_[i_] != '>') Fail("expected '>' to end </" + std::string(name));
    ++i_;
    stack_.pop_back();
  }

  std::string_view s_;
  size_t i_ = 0;
  std::vector<Open> stack_;
  UrdfOutline outline_;
};

// The joints must make a tree of the links: urdfdom itself accepts a link that is the child of two
// joints (the last one wins) and loops away from the root (which would make the walk up a finger
// endless), and it leaks the links of a loop it rejects. So the check runs before urdfdom does.
void CheckTree(const UrdfOutline& o) {
  if (!o.robot) return;  // urdfdom says what is missing
  std::unordered_map<std::string_view, int> link_index;
  for (const std::string_view link : o.links) {
    GRASP_CHECK_ARG(link_index.emplace(link, static_cast<int>(link_index.size())).second,
                    "urdf: malformed: two links named " << Quoted(link));
  }
  std::unordered_set<std::string_view> joint_names;
  std::vector<int> parent(o.links.size(), -1);        // per link: its parent link
  std::vector<int> parent_joint(o.links.size(), -1);  // per link: the joint from its parent
  for (size_t j = 0; j < o.joints.size(); ++j) {
    const RawJoint& rj = o.joints[j];
    const std::string where = "urdf: malformed: joint " + Quoted(rj.name);
    GRASP_CHECK_ARG(joint_names.insert(rj.name).second,
                    "urdf: malformed: two joints named " << Quoted(rj.name));
    GRASP_CHECK_ARG(!rj.parent.empty(), where << ": expected <parent link=\"...\"/>, got none");
    GRASP_CHECK_ARG(!rj.child.empty(), where << ": expected <child link=\"...\"/>, got none");
    const auto p = link_index.find(rj.parent);
    GRASP_CHECK_ARG(p != link_index.end(),
                    where << ": parent link " << Quoted(rj.parent) << " is not a link of the robot");
    const auto c = link_index.find(rj.child);
    GRASP_CHECK_ARG(c != link_index.end(),
                    where << ": child link " << Quoted(rj.child) << " is not a link of the robot");
    GRASP_CHECK_ARG(p->second != c->second, where << ": link " << Quoted(rj.child) << " is its own parent");
    GRASP_CHECK_ARG(parent[c->second] < 0, "urdf: malformed: link "
                                               << Quoted(rj.child) << " is the child of two joints, "
                                               << Quoted(o.joints[parent_joint[c->second]].name) << " and "
                                               << Quoted(rj.name));
    parent[c->second] = p->second;
    parent_joint[c->second] = static_cast<int>(j);
  }
  // With one parent per link, a loop is found by walking up from every link; each link is walked
  // once (state 2 once its ancestors are known to reach a root).
  std::vector<char> state(o.links.size(), 0);
  std::vector<int> path;
  for (size_t start = 0; start < o.links.size(); ++start) {
    path.clear();
    int l = static_cast<int>(start);
    while (l >= 0 && state[l] == 0) {
      state[l] = 1;
      path.push_back(l);
      l = parent[l];
    }
    GRASP_CHECK_ARG(l < 0 || state[l] == 2,
                    "urdf: malformed: link " << Quoted(o.links[l]) << " is its own ancestor (joint "
                                             << Quoted(o.joints[parent_joint[l]].name) << " closes a loop)");
    for (const int k : path) state[k] = 2;
  }
}

urdf::ModelInterfaceSharedPtr ParseUrdf(const std::string& xml) {
  CheckTree(UrdfScanner(xml).Scan());
  static CapturingOutputHandler handler;
  static std::once_flag once;
  std::call_once(once, [] { console_bridge::useOutputHandler(&handler); });
  CapturingOutputHandler::Buffer().clear();
  urdf::ModelInterfaceSharedPtr model;
  try {
    model = urdf::parseURDF(xml);
  } catch (const std::exception& e) {
    GRASP_CHECK_ARG(false, "urdf: malformed: " << e.what());
  } catch (...) {
    GRASP_CHECK_ARG(false, "urdf: malformed: the parser failed");
  }
  GRASP_CHECK_ARG(model != nullptr, "urdf: malformed: " << (CapturingOutputHandler::Buffer().empty()
                                                                ? std::string("the parser rejected it")
                                                                : CapturingOutputHandler::Buffer()));
  return model;
}

Eigen::Isometry3d ToIsometry(const urdf::Pose& pose) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  const Eigen::Quaterniond q(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z);
  X.linear() = q.norm() > 0.0 ? q.normalized().toRotationMatrix() : Eigen::Matrix3d::Constant(NAN);
  X.translation() << pose.position.x, pose.position.y, pose.position.z;
  return X;
}

// urdfdom 3.0.1 reads numbers with a classic-locale stream and rejects what is not entirely one
// finite double ("nan", "inf", "1e999", "1.0abc", "1,0", "0x10"; "1e-400" becomes 0), naming the joint
// and the element in its error. These checks state the same for every number used here, whatever
// urdfdom does.
void CheckNumbers(const urdf::Joint& j) {
  const std::string where = "joint " + Quoted(j.name);
  const urdf::Pose& X = j.parent_to_joint_origin_transform;
  GRASP_CHECK_ARG(std::isfinite(X.position.x) && std::isfinite(X.position.y) && std::isfinite(X.position.z),
                  where << ": <origin xyz> is not finite");
  GRASP_CHECK_ARG(std::isfinite(X.rotation.x) && std::isfinite(X.rotation.y) && std::isfinite(X.rotation.z) &&
                      std::isfinite(X.rotation.w),
                  where << ": <origin rpy> is not finite");
  if (j.type == urdf::Joint::FIXED) return;
  GRASP_CHECK_ARG(std::isfinite(j.axis.x) && std::isfinite(j.axis.y) && std::isfinite(j.axis.z),
                  where << ": <axis xyz> is not finite");
  GRASP_CHECK_ARG(j.axis.x * j.axis.x + j.axis.y * j.axis.y + j.axis.z * j.axis.z > 1e-18,
                  where << ": <axis xyz> has zero length");
  if (j.limits != nullptr) {
    GRASP_CHECK_ARG(std::isfinite(j.limits->lower), where << ": <limit lower> is not finite");
    GRASP_CHECK_ARG(std::isfinite(j.limits->upper), where << ": <limit upper> is not finite");
  }
  if (j.mimic != nullptr) {
    GRASP_CHECK_ARG(std::isfinite(j.mimic->multiplier), where << ": <mimic multiplier> is not finite");
    GRASP_CHECK_ARG(std::isfinite(j.mimic->offset), where << ": <mimic offset> is not finite");
  }
}

const char* JointTypeName(int type) {
  switch (type) {
    case urdf::Joint::REVOLUTE:
      return "revolute";
    case urdf::Joint::CONTINUOUS:
      return "continuous";
    case urdf::Joint::PRISMATIC:
      return "prismatic";
    case urdf::Joint::FLOATING:
      return "floating";
    case urdf::Joint::PLANAR:
      return "planar";
    case urdf::Joint::FIXED:
      return "fixed";
    default:
      return "unknown";
  }
}

}  // namespace

namespace {

// The HandModelSpec of a HandDescription, built finger by finger from its parsed URDF.
class SpecFromUrdf {
 public:
  SpecFromUrdf(const HandDescription& d, const urdf::ModelInterface& urdf) : d_(d), urdf_(urdf) {
    spec_.id = d.id;
    spec_.palm_link = d.palm_link;
    spec_.X_LF = d.palm_frame;
  }

  HandModelSpec Build() {
    for (size_t fi = 0; fi < d_.fingers.size(); ++fi) AddFinger(fi);
    ApplyLimitOverrides();
    AddCouplings();
    AddBodies();
    return std::move(spec_);
  }

 private:
  // The joints from the palm link down to finger fi's tip link, palm first.
  std::vector<urdf::JointSharedPtr> PathFromPalm(const FingerDescription& fd, const std::string& where) const {
    GRASP_CHECK_ARG(urdf_.getLink(fd.tip_link) != nullptr, where << ".tip_link: no link '" << fd.tip_link << "' in the URDF");
    // (CheckTree made the links a tree; the bound on the steps keeps the walk finite regardless.)
    std::vector<urdf::JointSharedPtr> path;
    for (urdf::LinkConstSharedPtr link = urdf_.getLink(fd.tip_link); link->name != d_.palm_link;
         link = link->getParent()) {
      GRASP_CHECK_ARG(
          link->parent_joint != nullptr && link->getParent() != nullptr && path.size() < urdf_.links_.size(),
          where << ".tip_link: link '" << fd.tip_link << "' is not below palm link '" << d_.palm_link << "'");
      path.push_back(link->parent_joint);
    }
    std::reverse(path.begin(), path.end());
    return path;
  }

  // Finger fi: its movable joints (fixed joints folded into the next one's origin, joints shared
  // with an earlier finger reused) and its fingertip.
  void AddFinger(size_t fi) {
    const FingerDescription& fd = d_.fingers[fi];
    const std::string where = "fingers[" + std::to_string(fi) + "] ('" + fd.name + "')";
    int parent = -1;
    Eigen::Isometry3d X_fixed = Eigen::Isometry3d::Identity();  // since the last movable joint
    for (const urdf::JointSharedPtr& uj : PathFromPalm(fd, where)) {
      CheckNumbers(*uj);
      const Eigen::Isometry3d X = ToIsometry(uj->parent_to_joint_origin_transform);
      GRASP_CHECK_ARG(X.matrix().allFinite(), "joint '" << uj->name << "': origin is not a finite pose");
      if (uj->type == urdf::Joint::FIXED) {
        X_fixed = X_fixed * X;
        continue;
      }
      GRASP_CHECK_ARG(
          uj->type == urdf::Joint::REVOLUTE || uj->type == urdf::Joint::PRISMATIC,
          "joint '" << uj->name << "' on " << where << ": expected a revolute or prismatic joint, got "
                    << JointTypeName(uj->type)
                    << (uj->type == urdf::Joint::CONTINUOUS ? " (no limits, so no dexterity)" : ""));
      GRASP_CHECK_ARG(uj->limits != nullptr, "joint '" << uj->name << "': expected <limit lower upper>, got none");
      const auto found = joint_index_.find(uj->name);
      if (found != joint_index_.end()) {  // a joint shared with an earlier finger
        parent = found->second;
        X_fixed = Eigen::Isometry3d::Identity();
        continue;
      }
      parent = AddJoint(*uj, parent, X_fixed * X);
      X_fixed = Eigen::Isometry3d::Identity();
    }
    GRASP_CHECK_ARG(parent >= 0, where << ": no revolute or prismatic joint between palm link '" << d_.palm_link
                                       << "' and tip link '" << fd.tip_link << "'");
    GRASP_CHECK_ARG(fd.tip_offset.allFinite(), where << ".tip_offset: not finite");
    Finger f;
    f.name = fd.name;
    f.chain = {parent};
    f.p_ET = X_fixed * fd.tip_offset;
    f.link_radius = fd.link_radius.value_or(kDefaultLinkRadius);
    spec_.fingers.push_back(f);
    // Its joints, tip last: where each link capsule ends (a stand-in body's segment).
    std::vector<int> chain;
    for (int j = parent; j >= 0; j = spec_.joints[j].parent) chain.insert(chain.begin(), j);
    for (size_t c = 0; c < chain.size(); ++c) {
      const Eigen::Vector3d next =
          c + 1 < chain.size() ? Eigen::Vector3d(spec_.joints[chain[c + 1]].X_AJ.translation()) : f.p_ET;
      capsule_end_.emplace(chain[c],
                           std::pair{next, f.link_radius});  // the first finger's, for a shared joint
      if (fd.link_radius) radius_given_.insert(chain[c]);
    }
  }

  // The frame that carries a link's bodies: the model joint whose child link it is, or that it
  // hangs from through fixed joints (its index, or -1 for the palm link), and the link's frame in
  // it; none for a link not on the hand (above the palm link, or below a joint of no finger).
  struct Carrier {
    int joint = -1;
    Eigen::Isometry3d X_JK = Eigen::Isometry3d::Identity();
  };
  std::optional<Carrier> CarrierOf(const urdf::Link& link) const {
    Carrier c;
    const urdf::Link* l = &link;
    for (size_t steps = 0; steps <= urdf_.links_.size(); ++steps) {  // (a tree: CheckTree)
      if (l->name == d_.palm_link) return c;
      const urdf::JointSharedPtr j = l->parent_joint;
      const urdf::LinkSharedPtr parent = l->getParent();
      if (j == nullptr || parent == nullptr) return std::nullopt;
      if (j->type != urdf::Joint::FIXED) {
        const auto found = joint_index_.find(j->name);
        if (found == joint_index_.end()) return std::nullopt;
        c.joint = found->second;
        return c;
      }
      c.X_JK = ToIsometry(j->parent_to_joint_origin_transform) * c.X_JK;
      l = parent.get();
    }
    return std::nullopt;
  }

  // Every link on the hand gives its <collision> primitives as bodies, in the frame of the joint
  // that carries it. A mesh (whose file the loader never opens) or a primitive it cannot use is a
  // warning; on a finger link, the finger's link capsule then stands in for the link. A finger
  // whose description gives link_radius keeps its capsules only.
  void AddBodies() {
    for (const auto& entry : urdf_.links_) {  // by name: the same order every time
      const urdf::Link& link = *entry.second;
      if (link.collision_array.empty()) continue;
      const std::optional<Carrier> carrier = CarrierOf(link);
      if (!carrier || radius_given_.count(carrier->joint) > 0) continue;
      bool stand_in = false;
      for (const urdf::CollisionSharedPtr& collision : link.collision_array) {
        const std::optional<std::string> problem = AddPrimitive(link.name, *carrier, *collision);
        if (!problem) continue;
        stand_in = true;
        spec_.warnings.push_back(
            "link " + Quoted(link.name) + ": <collision> " + *problem +
            (carrier->joint < 0 ? "; the palm has no body for it" : "; its finger's link capsule stands in"));
      }
      if (stand_in && carrier->joint >= 0) AddStandIn(link.name, carrier->joint);
    }
  }

  // The primitive as a body; what keeps it from being one, if anything.
  std::optional<std::string> AddPrimitive(const std::string& link, const Carrier& carrier,
                                          const urdf::Collision& collision) {
    if (collision.geometry == nullptr) return std::string("without geometry");
    CollisionBody b;
    b.link = link;
    b.joint = carrier.joint;
    b.X_JB = carrier.X_JK * ToIsometry(collision.origin);
    std::ostringstream what;
    switch (collision.geometry->type) {
      case urdf::Geometry::MESH: {
        const auto& mesh = static_cast<const urdf::Mesh&>(*collision.geometry);
        return "mesh " + Quoted(mesh.filename) + " not read (the loader opens no file)";
      }
      case urdf::Geometry::SPHERE:
        b.shape = BodyShape::kSphere;
        b.radius = static_cast<const urdf::Sphere&>(*collision.geometry).radius;
        what << "sphere of radius " << b.radius;
        break;
      case urdf::Geometry::BOX: {
        const urdf::Vector3& dim = static_cast<const urdf::Box&>(*collision.geometry).dim;
        b.shape = BodyShape::kBox;
        b.size << dim.x, dim.y, dim.z;
        what << "box of size " << b.size.x() << " x " << b.size.y() << " x " << b.size.z();
        break;
      }
      case urdf::Geometry::CYLINDER: {
        const auto& cylinder = static_cast<const urdf::Cylinder&>(*collision.geometry);
        b.shape = BodyShape::kCylinder;
        b.radius = cylinder.radius;
        b.length = cylinder.length;
        what << "cylinder of radius " << b.radius << " and length " << b.length;
        break;
      }
      default:
        return std::string("of an unknown geometry");
    }
    if (!BodySizesUsable(b))
      return what.str() + " skipped: expected sizes > 0 and at most " + std::to_string(kMaxBodySize) + " m";
    if (!b.X_JB.matrix().allFinite()) return what.str() + " skipped: its origin is not a finite pose";
    spec_.bodies.push_back(b);
    return std::nullopt;
  }

  // The link capsule of joint `joint`'s link: from its origin to the next joint's or the fingertip.
  void AddStandIn(const std::string& link, int joint) {
    const auto& [end, radius] = capsule_end_.at(joint);
    CollisionBody b;
    b.link = link;
    b.joint = joint;
    b.shape = BodyShape::kCapsule;
    b.radius = radius;
    b.length = end.norm();
    b.X_JB.translation() = 0.5 * end;
    if (b.length > 0.0)
      b.X_JB.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), end).toRotationMatrix();
    b.stand_in = true;
    spec_.bodies.push_back(b);
  }

  // A movable joint (revolute or prismatic, with limits) below `parent`; returns its index.
  int AddJoint(const urdf::Joint& uj, int parent, const Eigen::Isometry3d& X_AJ) {
    Joint j;
    j.name = uj.name;
    j.type = uj.type == urdf::Joint::REVOLUTE ? JointType::kRevolute : JointType::kPrismatic;
    j.parent = parent;
    j.X_AJ = X_AJ;
    j.axis_J << uj.axis.x, uj.axis.y, uj.axis.z;
    j.lower = uj.limits->lower;
    j.upper = uj.limits->upper;
    const int index = static_cast<int>(spec_.joints.size());
    joint_index_.emplace(j.name, index);
    spec_.joints.push_back(j);
    if (uj.mimic != nullptr) mimics_.emplace_back(uj.name, uj.mimic);
    return index;
  }

  // joint_limits replace the URDF's; a URDF limit pair not replaced must be ordered.
  void ApplyLimitOverrides() {
    for (size_t i = 0; i < d_.joint_limits.size(); ++i) {
      const JointLimitOverride& o = d_.joint_limits[i];
      const auto it = joint_index_.find(o.joint);
      GRASP_CHECK_ARG(it != joint_index_.end(),
                      "joint_limits[" << i << "].joint: '" << o.joint << "' is not a movable joint of any finger");
      GRASP_CHECK_ARG(std::isfinite(o.lower) && std::isfinite(o.upper) && o.lower < o.upper,
                      "joint_limits[" << i << "]: expected finite lower < upper, got [" << o.lower << ", " << o.upper
                                      << "]");
      spec_.joints[it->second].lower = o.lower;
      spec_.joints[it->second].upper = o.upper;
    }
    for (const Joint& j : spec_.joints) {
      const bool overridden = std::any_of(d_.joint_limits.begin(), d_.joint_limits.end(),
                                          [&](const JointLimitOverride& o) { return o.joint == j.name; });
      GRASP_CHECK_ARG(overridden || j.lower < j.upper, "joint '" << j.name << "': expected <limit lower> below upper, got lower="
                                                                 << j.lower << " upper=" << j.upper);
    }
  }

  // The description's couplings, then the URDF's <mimic> of every joint they do not name.
  void AddCouplings() {
    for (size_t i = 0; i < d_.couplings.size(); ++i) {
      GRASP_CHECK_ARG(joint_index_.count(d_.couplings[i].joint) > 0,
                      "couplings[" << i << "].joint: '" << d_.couplings[i].joint
                                   << "' is not a movable joint of any finger");
      GRASP_CHECK_ARG(joint_index_.count(d_.couplings[i].source_joint) > 0,
                      "couplings[" << i << "].source_joint: '" << d_.couplings[i].source_joint
                                   << "' is not a movable joint of any finger");
      spec_.couplings.push_back(d_.couplings[i]);
    }
    for (const auto& entry : mimics_) {
      const std::string& name = entry.first;  // no structured binding: Clang 14 cannot capture one
      const auto& mimic = entry.second;
      const bool overridden = std::any_of(d_.couplings.begin(), d_.couplings.end(),
                                          [&](const JointCoupling& c) { return c.joint == name; });
      if (overridden) continue;
      GRASP_CHECK_ARG(joint_index_.count(mimic->joint_name) > 0,
                      "joint '" << name << "': <mimic joint='" << mimic->joint_name
                                << "'> names no movable joint of any finger");
      spec_.couplings.push_back({name, mimic->joint_name, mimic->multiplier, mimic->offset});
    }
  }

  const HandDescription& d_;
  const urdf::ModelInterface& urdf_;
  HandModelSpec spec_;
  std::unordered_map<std::string, int> joint_index_;
  std::vector<std::pair<std::string, urdf::JointMimicSharedPtr>> mimics_;
  // Per joint: its link capsule's far end in its child frame and radius (the first finger's).
  std::unordered_map<int, std::pair<Eigen::Vector3d, double>> capsule_end_;
  std::unordered_set<int> radius_given_;  // joints of fingers whose description gives link_radius
};

}  // namespace

HandModelPtr LoadHand(const HandDescription& d) {
  GRASP_CHECK_ARG(!d.id.empty(), "id: expected a hand id, got an empty one");
  GRASP_CHECK_ARG(!d.urdf.empty(), "urdf: expected URDF XML text, got an empty string");
  GRASP_CHECK_ARG(!d.fingers.empty(), "fingers: expected at least one finger, got none");
  const urdf::ModelInterfaceSharedPtr urdf = ParseUrdf(d.urdf);
  GRASP_CHECK_ARG(urdf->getLink(d.palm_link) != nullptr,
                  "palm_link: no link '" << d.palm_link << "' in robot '" << urdf->getName() << "'");
  return HandModel::Create(SpecFromUrdf(d, *urdf).Build());
}

}  // namespace grasp
