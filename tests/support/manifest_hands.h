#pragma once

// The six real robot hands of the shared folder, loaded once from the project's manifests
// (tests/data/hands/*.hand.json) exactly as graspd --hands-dir loads them. Needs
// GRASP_TEST_DATA_DIR (tests/data) and grasp::wire.

#include <string>

#include "hand_registry.h"

namespace grasp::testing {

inline const wire::HandRegistry& ManifestHands() {
  static const wire::HandRegistry* registry = [] {
    auto* r = new wire::HandRegistry();
    r->LoadDirectory(std::string(GRASP_TEST_DATA_DIR) + "/hands", 1 << 22);
    return r;
  }();
  return *registry;
}

}  // namespace grasp::testing
