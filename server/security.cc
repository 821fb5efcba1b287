#include "security.h"

#include <grpcpp/security/server_credentials.h>

#include <fstream>
#include <sstream>
#include <stdexcept>

namespace grasp::server {
namespace {

// Equal strings, in time that depends only on the lengths.
bool ConstantTimeEqual(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

}  // namespace

std::string ReadSecretFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::shared_ptr<grpc::ServerCredentials> MakeServerCredentials(const SecurityOptions& o) {
  if (o.tls_cert_file.empty() != o.tls_key_file.empty())
    throw std::runtime_error("--tls-cert and --tls-key go together");
  if (o.tls_cert_file.empty()) {
    if (!o.tls_client_ca_file.empty()) throw std::runtime_error("--tls-client-ca needs --tls-cert and --tls-key");
    return grpc::InsecureServerCredentials();
  }
  const bool mutual = !o.tls_client_ca_file.empty();
  grpc::SslServerCredentialsOptions ssl(mutual ? GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY
                                               : GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  ssl.pem_key_cert_pairs.push_back({ReadSecretFile(o.tls_key_file), ReadSecretFile(o.tls_cert_file)});
  if (mutual) ssl.pem_root_certs = ReadSecretFile(o.tls_client_ca_file);
  return grpc::SslServerCredentials(ssl);
}

std::vector<std::string> LoadTokens(const std::string& path) {
  std::istringstream lines(ReadSecretFile(path));
  std::vector<std::string> tokens;
  for (std::string line; std::getline(lines, line);) {
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const size_t last = line.find_last_not_of(" \t\r");
    tokens.push_back(line.substr(first, last - first + 1));
  }
  if (tokens.empty()) throw std::runtime_error(path + " holds no token");
  return tokens;
}

bool Authorized(const grpc::ServerContext& context, const std::vector<std::string>& tokens) {
  if (tokens.empty()) return true;
  const auto& md = context.client_metadata();
  const auto it = md.find("authorization");
  if (it == md.end()) return false;
  const std::string value(it->second.data(), it->second.size());
  const std::string prefix = "Bearer ";
  if (value.compare(0, prefix.size(), prefix) != 0) return false;
  const std::string token = value.substr(prefix.size());
  bool ok = false;
  for (const std::string& t : tokens) ok = ConstantTimeEqual(token, t) || ok;  // no early exit
  return ok;
}

}  // namespace grasp::server
