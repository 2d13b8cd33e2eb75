#include "auth.h"

#include <fstream>
#include <sstream>
#include <stdexcept>

namespace lprnet::server {
namespace {

// Compares in time independent of where the strings differ, so a token cannot be guessed
// byte by byte from response times.
bool SameSecret(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= a[i] ^ (i < b.size() ? b[i] : 0);
  return diff == 0;
}

}  // namespace

Auth Auth::FromFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read token file " + path);
  Auth auth;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream fields(line);
    std::string token, scopes;
    if (!(fields >> token)) continue;
    if (!(fields >> scopes)) {
      throw std::runtime_error(path + ":" + std::to_string(number) + ": token without scopes");
    }
    std::stringstream list(scopes);
    for (std::string scope; std::getline(list, scope, ',');) {
      if (scope != "register" && scope != "train") {
        throw std::runtime_error(path + ":" + std::to_string(number) + ": unknown scope '" + scope +
                                 "' (register, train)");
      }
      auth.tokens_[token].insert(scope);
    }
  }
  if (auth.tokens_.empty()) throw std::runtime_error("token file " + path + " has no tokens");
  return auth;
}

grpc::Status Auth::Check(const grpc::ServerContext& context, const std::string& scope) const {
  if (!enabled()) return grpc::Status::OK;
  const auto& meta = context.client_metadata();
  const auto it = meta.find("authorization");
  const std::string prefix = "Bearer ";
  if (it == meta.end() || it->second.size() <= prefix.size() ||
      std::string(it->second.data(), prefix.size()) != prefix) {
    return {grpc::StatusCode::UNAUTHENTICATED, "missing 'authorization: Bearer <token>'"};
  }
  const std::string presented(it->second.data() + prefix.size(), it->second.size() - prefix.size());
  const std::set<std::string>* scopes = nullptr;
  for (const auto& [token, granted] : tokens_) {
    if (SameSecret(token, presented)) scopes = &granted;
  }
  if (!scopes) return {grpc::StatusCode::UNAUTHENTICATED, "unknown token"};
  if (!scopes->count(scope)) {
    return {grpc::StatusCode::PERMISSION_DENIED, "token lacks the '" + scope + "' scope"};
  }
  return grpc::Status::OK;
}

}  // namespace lprnet::server
