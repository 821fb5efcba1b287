#include "security.h"

#include "connection_gate.h"

#include <grpcpp/security/server_credentials.h>
#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include <fstream>
#include <memory>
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

struct BioFree {
  void operator()(BIO* b) const { BIO_free(b); }
};
struct X509Free {
  void operator()(X509* x) const { X509_free(x); }
};
struct KeyFree {
  void operator()(EVP_PKEY* k) const { EVP_PKEY_free(k); }
};
using Bio = std::unique_ptr<BIO, BioFree>;
using Certificate = std::unique_ptr<X509, X509Free>;
using PrivateKey = std::unique_ptr<EVP_PKEY, KeyFree>;

Bio MemoryBio(const std::string& pem) { return Bio(BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size()))); }

// The PEM certificates of a file, in order; throws naming the flag and the file when it holds none
// (or a block that does not parse).
std::vector<Certificate> ReadCertificates(const std::string& flag, const std::string& path, const std::string& pem) {
  const Bio bio = MemoryBio(pem);
  std::vector<Certificate> chain;
  for (;;) {
    Certificate c(PEM_read_bio_X509(bio.get(), nullptr, nullptr, nullptr));
    if (!c) break;
    chain.push_back(std::move(c));
  }
  // The loop ends on the first block that is not a certificate: "no start line" after the last one
  // is the normal end; anything else is a broken certificate.
  const unsigned long error = ERR_peek_last_error();
  const bool clean_end = ERR_GET_REASON(error) == PEM_R_NO_START_LINE;
  ERR_clear_error();
  if (chain.empty()) throw std::runtime_error(flag + " " + path + ": no PEM certificate in it");
  if (!clean_end) throw std::runtime_error(flag + " " + path + ": a PEM certificate in it does not parse");
  return chain;
}

}  // namespace

void CheckTlsFiles(const std::string& cert_path, const std::string& cert_pem, const std::string& key_path,
                   const std::string& key_pem, const std::string& ca_path, const std::string& ca_pem) {
  const std::vector<Certificate> chain = ReadCertificates("--tls-cert", cert_path, cert_pem);
  const Bio key_bio = MemoryBio(key_pem);
  // A passphrase callback that gives none: an encrypted key fails here instead of prompting.
  const PrivateKey key(PEM_read_bio_PrivateKey(key_bio.get(), nullptr, [](char*, int, int, void*) { return 0; }, nullptr));
  ERR_clear_error();
  if (!key) throw std::runtime_error("--tls-key " + key_path + ": not an unencrypted PEM private key");
  if (X509_check_private_key(chain.front().get(), key.get()) != 1) {
    ERR_clear_error();
    throw std::runtime_error("--tls-key " + key_path + " does not match the certificate in --tls-cert " + cert_path);
  }
  if (!ca_path.empty()) (void)ReadCertificates("--tls-client-ca", ca_path, ca_pem);
}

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
  const std::string key = ReadSecretFile(o.tls_key_file), cert = ReadSecretFile(o.tls_cert_file);
  const std::string ca = mutual ? ReadSecretFile(o.tls_client_ca_file) : std::string();
  // gRPC only logs a bad key pair ("Invalid private key") and then serves a port on which every
  // handshake, and so every call, hangs until its deadline: checked here instead.
  CheckTlsFiles(o.tls_cert_file, cert, o.tls_key_file, key, o.tls_client_ca_file, ca);
  ssl.pem_key_cert_pairs.push_back({key, cert});
  if (mutual) ssl.pem_root_certs = ca;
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

int MatchingToken(const grpc::ServerContext& context, const std::vector<std::string>& tokens) {
  const auto& md = context.client_metadata();
  const auto it = md.find("authorization");
  if (it == md.end()) return -1;
  const std::string value(it->second.data(), it->second.size());
  const std::string prefix = "Bearer ";
  if (value.compare(0, prefix.size(), prefix) != 0) return -1;
  const std::string token = value.substr(prefix.size());
  int found = -1;
  for (size_t i = 0; i < tokens.size(); ++i)  // no early exit
    if (ConstantTimeEqual(token, tokens[i]) && found < 0) found = static_cast<int>(i);
  return found;
}

bool Authorized(const grpc::ServerContext& context, const std::vector<std::string>& tokens) {
  return tokens.empty() || MatchingToken(context, tokens) >= 0;
}

std::string CallerOf(const grpc::ServerContext& context, const std::vector<std::string>& tokens) {
  if (!tokens.empty()) {
    const int token = MatchingToken(context, tokens);
    if (token >= 0) return "token:" + std::to_string(token);
  }
  const std::shared_ptr<const grpc::AuthContext> auth = context.auth_context();
  if (auth && auth->IsPeerAuthenticated()) {
    const std::vector<grpc::string_ref> names = auth->GetPeerIdentity();
    if (!names.empty()) return "cert:" + std::string(names.front().data(), names.front().size());
  }
  return "peer:" + ConnectionGate::PeerHostOf(ConnectionGate::ClientPeer(context.peer()));
}

}  // namespace grasp::server
