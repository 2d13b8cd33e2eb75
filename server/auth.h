// Bearer tokens with two scopes: "register" (Register, RegisterFused, Evaluate) and "train"
// (Training and Models). Without a token file every call is allowed.
#pragma once

#include <grpcpp/grpcpp.h>

#include <map>
#include <set>
#include <string>

namespace lprnet::server {

class Auth {
 public:
  Auth() = default;
  /// Reads "<token> <scope>[,<scope>]" lines ('#' comments); throws std::runtime_error.
  static Auth FromFile(const std::string& path);
  bool enabled() const { return !tokens_.empty(); }
  /// OK, UNAUTHENTICATED (no or unknown token) or PERMISSION_DENIED (scope missing).
  grpc::Status Check(const grpc::ServerContext& context, const std::string& scope) const;

 private:
  std::map<std::string, std::set<std::string>> tokens_;
};

}  // namespace lprnet::server
