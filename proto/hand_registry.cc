#include "hand_registry.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/util/json_util.h>
#include <openssl/evp.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "conversions.h"
#include "grasp/builtin_hands.h"
#include "grasp/validate.h"
#include "grasp/urdf_loader.h"
#include "grasp/safe_text.h"

namespace grasp::wire {
namespace fs = std::filesystem;

namespace {

// The field path of a loader error: one about a description field (fingers[1].tip_link, couplings,
// joint_limits, ...) already starts with the field's name; one about the URDF's own content (a
// joint, a link, the XML) is the urdf field's.
std::string DescriptionErrorPath(const std::string& what) {
  for (const std::string field : {"urdf", "id", "palm_link", "fingers", "couplings", "palm_frame", "joint_limits"}) {
    if (what.compare(0, field.size(), field) == 0 &&
        (what.size() == field.size() || std::string(":.[ ").find(what[field.size()]) != std::string::npos))
      return "hand.description." + what;
  }
  return "hand.description.urdf: " + what;
}

// The loader's refusal of a description as the FieldError of its field: the path up to the
// first ": ", the rest its message.
FieldError DescriptionError(const std::string& what) {
  const std::string text = DescriptionErrorPath(what);
  const size_t colon = text.find(": ");
  if (colon == std::string::npos) return FieldError(text, "rejected by the loader");
  return FieldError(text.substr(0, colon), text.substr(colon + 2));
}

}  // namespace

HandRegistry::HandRegistry(std::size_t inline_cache_size) : inline_cache_size_(inline_cache_size) {
  Add(MakeBh3Hand(), "built-in", hands_);
  Add(MakeBh3PaperHand(), "built-in", hands_);
}

std::string HandRegistry::ContentHash(const v1::HandDescription& description) {
  std::string bytes;
  {
    google::protobuf::io::StringOutputStream out(&bytes);
    google::protobuf::io::CodedOutputStream coded(&out);
    coded.SetSerializationDeterministic(true);
    description.SerializeToCodedStream(&coded);
  }
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), digest, &length, EVP_sha256(), nullptr) != 1)
    throw std::runtime_error("SHA-256 of a hand description failed");
  return std::string(reinterpret_cast<const char*>(digest), length);
}

HandRegistry::CacheStats HandRegistry::InlineCacheStats() const {
  const std::lock_guard<std::mutex> lock(inline_mutex_);
  return {inline_lru_.size(), hits_, misses_};
}

void HandRegistry::Add(HandModelPtr model, const std::string& source,
                       std::unordered_map<std::string, Entry>& into) const {
  const std::string id = model->id();
  const auto existing = into.find(id);
  if (existing != into.end())
    throw std::runtime_error(source + ": id: hand '" + id + "' is already defined by " +
                             existing->second.source);
  into.emplace(id, Entry{std::move(model), source});
}

void HandRegistry::LoadDirectory(const std::string& dir, std::size_t max_urdf_bytes) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw std::runtime_error(dir + ": not a directory");
  std::vector<fs::path> manifests;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (e.is_regular_file() && name.size() > 10 && name.compare(name.size() - 10, 10, ".hand.json") == 0)
      manifests.push_back(e.path());
  }
  std::sort(manifests.begin(), manifests.end());
  auto read = [&](const fs::path& path, const std::string& what) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error(what + ": cannot read " + path.string());
    const auto size = fs::file_size(path, ec);
    if (!ec && size > max_urdf_bytes)
      throw std::runtime_error(what + ": " + path.string() + " is " + std::to_string(size) +
                               " bytes, over the limit of " + std::to_string(max_urdf_bytes));
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
  };

  std::unordered_map<std::string, Entry> loaded = hands_;  // all or nothing
  for (const fs::path& path : manifests) {
    const std::string file = path.string();
    v1::HandDescription d;
    google::protobuf::util::JsonParseOptions options;
    options.ignore_unknown_fields = false;
    const auto status = google::protobuf::util::JsonStringToMessage(read(path, file), &d, options);
    if (!status.ok())
      throw std::runtime_error(file +
                               ": not a HandDescription in proto3 JSON: " + std::string(status.message()));
    std::string urdf;
    if (d.urdf_source_case() == v1::HandDescription::kUrdfFile) {
      if (d.urdf_file().empty()) throw std::runtime_error(file + ": urdf_file: empty");
      const fs::path urdf_path = fs::path(d.urdf_file()).is_absolute() ? fs::path(d.urdf_file())
                                                                       : path.parent_path() / d.urdf_file();
      urdf = read(urdf_path, file + ": urdf_file");
    } else {
      urdf = d.urdf();
    }
    try {
      Add(LoadHand(FromProto(d, std::move(urdf))), file, loaded);
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error(file + ": " + e.what());
    }
  }
  hands_ = std::move(loaded);
}

HandModelPtr HandRegistry::Find(const std::string& id) const {
  const auto it = hands_.find(id);
  return it == hands_.end() ? nullptr : it->second.model;
}

std::vector<HandRegistry::Entry> HandRegistry::List() const {
  std::vector<Entry> out;
  for (const auto& [id, entry] : hands_) out.push_back(entry);
  std::sort(out.begin(), out.end(),
            [](const Entry& a, const Entry& b) { return a.model->id() < b.model->id(); });
  return out;
}

grpc::Status HandRegistry::Resolve(const v1::HandSource& source, HandModelPtr* model, bool* cached) {
  if (cached != nullptr) *cached = false;
  if (source.source_case() == v1::HandSource::kHandId) {
    *model = Find(source.hand_id());
    if (*model == nullptr) {
      std::string ids;
      for (const Entry& e : List()) ids += (ids.empty() ? "" : ", ") + e.model->id();
      return grpc::Status(grpc::StatusCode::NOT_FOUND,
                          "hand.hand_id: no hand '" + SafeText(source.hand_id(), 64) + "' (known: " + ids + ")");
    }
    return grpc::Status::OK;
  }
  const std::string key = ContentHash(source.description());
  {
    const std::lock_guard<std::mutex> lock(inline_mutex_);
    const auto it = inline_index_.find(key);
    if (it != inline_index_.end()) {
      inline_lru_.splice(inline_lru_.begin(), inline_lru_, it->second);
      *model = it->second->second;
      ++hits_;
      if (cached != nullptr) *cached = true;
      return grpc::Status::OK;
    }
    ++misses_;
  }
  try {
    *model = LoadHand(FromProto(source.description(), source.description().urdf()));
  } catch (const std::invalid_argument& e) {
    throw DescriptionError(e.what());  // the caller's Handle makes it INVALID_ARGUMENT
  }
  const std::lock_guard<std::mutex> lock(inline_mutex_);
  if (inline_cache_size_ > 0 && inline_index_.count(key) == 0) {
    inline_lru_.emplace_front(key, *model);
    inline_index_[key] = inline_lru_.begin();
    if (inline_lru_.size() > inline_cache_size_) {
      inline_index_.erase(inline_lru_.back().first);
      inline_lru_.pop_back();
    }
  }
  return grpc::Status::OK;
}

}  // namespace grasp::wire
