// Makes the binary request seeds of tests/fuzz/corpus/requests from the JSON requests in
// tests/fuzz/seeds/requests (run by tests/fuzz/make_corpus.sh; not part of any test).
//
// Usage: fuzz_make_corpus <json-dir> <urdf-corpus-dir> <out-dir>
//
// A file plan_<name>.json is a PlanGraspRequest, evaluate_<name>.json an EvaluateDexterityRequest
// (proto3 JSON). An inline hand whose urdf is "@<file>" gets the URDF of <urdf-corpus-dir>/<file>
// (the URDF fuzzer's input format: its first line, the manifest, is dropped). The seed
// <out-dir>/<name-of-json>.bin is the selector byte (0: plan, 1: evaluate, as requests_fuzzer.cc
// reads it) followed by the deterministic binary serialization.

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

#include "graspplan/v1/grasp_planner.pb.h"

namespace {

namespace fs = std::filesystem;
namespace v1 = ::graspplan::v1;

std::string Read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + p.string());
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void ResolveUrdf(v1::HandSource* hand, const fs::path& urdf_dir) {
  if (!hand->has_description()) return;
  v1::HandDescription* d = hand->mutable_description();
  if (d->urdf().empty() || d->urdf()[0] != '@') return;
  const std::string text = Read(urdf_dir / d->urdf().substr(1));
  const size_t newline = text.find('\n');
  d->set_urdf(newline == std::string::npos ? std::string() : text.substr(newline + 1));
}

std::string Serialize(const google::protobuf::Message& m) {
  std::string out;
  {
    google::protobuf::io::StringOutputStream stream(&out);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    if (!m.SerializeToCodedStream(&coded)) throw std::runtime_error("cannot serialize");
  }
  return out;
}

template <typename Request>
std::string Make(const fs::path& json, const fs::path& urdf_dir) {
  Request request;
  const auto status = google::protobuf::util::JsonStringToMessage(Read(json), &request);
  if (!status.ok()) throw std::runtime_error(json.string() + ": " + status.ToString());
  ResolveUrdf(request.mutable_hand(), urdf_dir);
  return Serialize(request);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s <json-dir> <urdf-corpus-dir> <out-dir>\n", argv[0]);
    return 2;
  }
  try {
    const fs::path json_dir(argv[1]), urdf_dir(argv[2]), out_dir(argv[3]);
    std::vector<fs::path> files;
    for (const fs::directory_entry& e : fs::directory_iterator(json_dir))
      if (e.path().extension() == ".json") files.push_back(e.path());
    std::sort(files.begin(), files.end());
    fs::create_directories(out_dir);
    for (const fs::path& f : files) {
      const std::string stem = f.stem().string();
      std::string bytes;
      if (stem.rfind("plan_", 0) == 0) {
        bytes = std::string(1, '\0') + Make<v1::PlanGraspRequest>(f, urdf_dir);
      } else if (stem.rfind("evaluate_", 0) == 0) {
        bytes = std::string(1, '\1') + Make<v1::EvaluateDexterityRequest>(f, urdf_dir);
      } else {
        throw std::runtime_error(f.string() + ": name must start with plan_ or evaluate_");
      }
      std::ofstream out(out_dir / (stem + ".bin"), std::ios::binary);
      out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
      if (!out) throw std::runtime_error("cannot write " + (out_dir / (stem + ".bin")).string());
      std::printf("%s.bin: %zu bytes\n", stem.c_str(), bytes.size());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_make_corpus: %s\n", e.what());
    return 1;
  }
  return 0;
}
