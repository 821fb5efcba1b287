#pragma once

// The hands a server knows: the built-in bh3, every manifest of its hands directory (loaded once at
// start-up, all or nothing), and inline descriptions from requests (parsed once per distinct
// description: cached by the SHA-256 of the description, least recently used out first).

#include <grpcpp/support/status.h>

#include <cstddef>
#include <list>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "grasp/hand_model.h"
#include "graspplan/v1/grasp_planner.pb.h"

namespace grasp::wire {

namespace v1 = ::graspplan::v1;

class HandRegistry {
 public:
  struct Entry {
    HandModelPtr model;
    std::string source;  ///< "built-in" or the manifest path
  };

  static constexpr std::size_t kDefaultInlineCacheSize = 32;

  /// The built-in hands only; at most `inline_cache_size` parsed inline hands are kept (0: none).
  explicit HandRegistry(std::size_t inline_cache_size = kDefaultInlineCacheSize);

  /// Loads every `*.hand.json` in `dir` (a HandDescription in proto3 JSON; `urdf_file` relative to
  /// the manifest). Throws std::runtime_error "<file>: <field>: <reason>" on the first broken
  /// manifest, leaving the registry as it was: a server must not serve half a directory.
  void LoadDirectory(const std::string& dir, std::size_t max_urdf_bytes);

  /// The hand with that id, or null.
  [[nodiscard]] HandModelPtr Find(const std::string& id) const;
  /// Every known hand, sorted by id.
  [[nodiscard]] std::vector<Entry> List() const;

  /// Resolves a request's hand: NOT_FOUND for an unknown id; a description the loader rejects throws
  /// the FieldError of its field ("hand.description.<field>: ..."; INVALID_ARGUMENT by ToStatus).
  /// `source` must have passed ValidateHandSource.
  /// `cached`, when given: set to whether an inline description was found parsed in the cache.
  [[nodiscard]] grpc::Status Resolve(const v1::HandSource& source, HandModelPtr* model, bool* cached = nullptr);

  /// Inline hands parsed so far, and how many requests found theirs in the cache.
  struct CacheStats {
    std::size_t size = 0;
    std::size_t hits = 0;
    std::size_t misses = 0;
  };
  [[nodiscard]] CacheStats InlineCacheStats() const;

  /// The cache key of a description: SHA-256 of its deterministic serialization (32 bytes).
  [[nodiscard]] static std::string ContentHash(const v1::HandDescription& description);

 private:
  void Add(HandModelPtr model, const std::string& source, std::unordered_map<std::string, Entry>& into) const;

  std::unordered_map<std::string, Entry> hands_;  // written only before serving
  // Inline hands by content hash, least recently used last.
  const std::size_t inline_cache_size_;
  mutable std::mutex inline_mutex_;
  std::size_t hits_ = 0, misses_ = 0;
  std::list<std::pair<std::string, HandModelPtr>> inline_lru_;
  std::unordered_map<std::string, std::list<std::pair<std::string, HandModelPtr>>::iterator> inline_index_;
};

}  // namespace grasp::wire
