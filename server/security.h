#pragma once

// Transport security and authentication of graspd: TLS (--tls-cert/--tls-key), mutual TLS
// (--tls-client-ca: client certificates required and verified against it) and bearer tokens
// (--auth-tokens FILE: one token per line; "authorization: Bearer <token>" metadata).

#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_context.h>

#include <memory>
#include <string>
#include <vector>

namespace grasp::server {

struct SecurityOptions {
  std::string tls_cert_file, tls_key_file, tls_client_ca_file, auth_tokens_file;
};

/// Reads a whole file; throws std::runtime_error naming it when it cannot.
[[nodiscard]] std::string ReadSecretFile(const std::string& path);

/// Throws std::runtime_error naming the flag and the file unless `cert_pem` holds PEM certificates
/// (a chain, the server's first), `key_pem` an unencrypted PEM private key that is the first
/// certificate's, and (when `ca_path` is not empty) `ca_pem` PEM certificates.
void CheckTlsFiles(const std::string& cert_path, const std::string& cert_pem, const std::string& key_path,
                   const std::string& key_pem, const std::string& ca_path, const std::string& ca_pem);

/// Insecure credentials without --tls-cert; TLS (and mTLS with a client CA) otherwise. Throws
/// std::runtime_error for unreadable or malformed files (CheckTlsFiles) or inconsistent flags (a
/// key without a certificate, a client CA without TLS).
[[nodiscard]] std::shared_ptr<grpc::ServerCredentials> MakeServerCredentials(const SecurityOptions& o);

/// The tokens of an --auth-tokens file: one per line, surrounding blanks trimmed, empty lines and
/// lines starting with '#' skipped. Throws std::runtime_error when it holds none.
[[nodiscard]] std::vector<std::string> LoadTokens(const std::string& path);

/// The index in `tokens` of the call's "authorization: Bearer T" token (compared in constant time
/// against every token), or -1 without one of them.
[[nodiscard]] int MatchingToken(const grpc::ServerContext& context, const std::vector<std::string>& tokens);

/// True when `tokens` is empty (no authentication) or the call carries one of them (MatchingToken).
[[nodiscard]] bool Authorized(const grpc::ServerContext& context, const std::vector<std::string>& tokens);

/// Who a call is for fairness (the solve queue): "token:I" for the I-th bearer token, else
/// "cert:NAME" for a verified client certificate's first identity, else "peer:HOST" for the
/// client's host as the connection gate counts it (ConnectionGate::PeerHostOf: the IPv4 address,
/// or the IPv6 /64; every connection from one host is one caller).
[[nodiscard]] std::string CallerOf(const grpc::ServerContext& context, const std::vector<std::string>& tokens);

}  // namespace grasp::server
