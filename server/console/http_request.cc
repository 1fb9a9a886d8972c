// Request helpers of ConsoleServer (http_internal.h): request targets and
// percent-decoding, the token a request presents, and the Host and Origin
// checks against DNS rebinding and cross-site requests.
#include <cctype>
#include <map>
#include <string>
#include <string_view>

#include "server/console/http_internal.h"

namespace cvbar::console_internal {
namespace {

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

bool EqualsNoCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i])))
      return false;
  return true;
}

// The host of "host:port", "[v6]:port" or "host", lower case.
std::string HostName(std::string_view host) {
  std::string_view name = host;
  if (!name.empty() && name.front() == '[') {
    const size_t close = name.find(']');
    name = close == std::string_view::npos ? name : name.substr(1, close - 1);
  } else if (const size_t colon = name.rfind(':'); colon != std::string_view::npos) {
    name = name.substr(0, colon);
  }
  std::string out(name);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool LoopbackHost(const std::string& name) {
  if (name == "localhost" || name == "::1") return true;
  boost::system::error_code ec;
  const asio::ip::address a = asio::ip::make_address(name, ec);
  return !ec && a.is_loopback();
}

}  // namespace

bool PercentDecode(std::string_view in, std::string* out) {
  out->clear();
  out->reserve(in.size());
  for (size_t i = 0; i < in.size(); ++i) {
    if (in[i] != '%') {
      out->push_back(in[i]);
      continue;
    }
    if (i + 2 >= in.size()) return false;  // needs two hex digits
    const int hi = HexValue(in[i + 1]), lo = HexValue(in[i + 2]);
    if (hi < 0 || lo < 0) return false;
    out->push_back(static_cast<char>(hi * 16 + lo));
    i += 2;
  }
  return true;
}

bool ParseTarget(std::string_view target, std::string* path,
                 std::map<std::string, std::string>* query) {
  if (target.empty() || target.front() != '/') return false;
  const size_t q = target.find('?');
  if (!PercentDecode(target.substr(0, q), path)) return false;
  query->clear();
  if (q == std::string_view::npos) return true;
  std::string_view rest = target.substr(q + 1);
  if (const size_t hash = rest.find('#'); hash != std::string_view::npos)
    rest = rest.substr(0, hash);
  while (!rest.empty()) {
    const size_t amp = rest.find('&');
    const std::string_view pair = rest.substr(0, amp);
    if (!pair.empty()) {
      const size_t eq = pair.find('=');
      std::string key, value;
      if (!PercentDecode(pair.substr(0, eq), &key)) return false;
      if (eq != std::string_view::npos && !PercentDecode(pair.substr(eq + 1), &value)) return false;
      (*query)[key] = std::move(value);
    }
    if (amp == std::string_view::npos) break;
    rest.remove_prefix(amp + 1);
  }
  return true;
}

std::string PresentedToken(const Request& req, const std::map<std::string, std::string>& query,
                           bool* from_query) {
  *from_query = false;
  if (auto it = query.find("token"); it != query.end()) {
    *from_query = true;
    return it->second;
  }
  if (auto it = req.find(http::field::authorization); it != req.end()) {
    const std::string_view value = Trim(std::string_view(it->value().data(), it->value().size()));
    if (value.size() > 7 && EqualsNoCase(value.substr(0, 7), "bearer "))
      return std::string(Trim(value.substr(7)));
    return std::string();  // another scheme: no token
  }
  for (auto it = req.find(http::field::cookie);
       it != req.end() && it->name() == http::field::cookie; ++it) {
    std::string_view rest(it->value().data(), it->value().size());
    while (!rest.empty()) {
      const size_t semi = rest.find(';');
      const std::string_view pair = Trim(rest.substr(0, semi));
      if (pair.size() > 12 && pair.substr(0, 12) == "cvbar_token=")
        return std::string(pair.substr(12));
      if (semi == std::string_view::npos) break;
      rest.remove_prefix(semi + 1);
    }
  }
  return std::string();
}

bool CookieSafe(std::string_view token) {
  if (token.empty()) return false;
  for (const char c : token) {
    const auto u = static_cast<unsigned char>(c);
    if (u <= 0x20 || u >= 0x7f || c == '"' || c == ',' || c == ';' || c == '\\') return false;
  }
  return true;
}

std::string CheckHostAndOrigin(const Request& req, bool tokens) {
  const auto host_it = req.find(http::field::host);
  const std::string_view host =
      host_it == req.end() ? std::string_view()
                           : std::string_view(host_it->value().data(), host_it->value().size());
  if (!tokens && !LoopbackHost(HostName(host)))
    return "host '" + LogEscape(host) +
           "' is not a loopback name (without tokens the console answers only to 127.0.0.1, "
           "localhost or [::1])";
  const auto origin_it = req.find(http::field::origin);
  if (origin_it == req.end()) return std::string();
  const std::string_view origin(origin_it->value().data(), origin_it->value().size());
  const std::string_view scheme = "http://";
  if (origin.size() > scheme.size() && EqualsNoCase(origin.substr(0, scheme.size()), scheme) &&
      EqualsNoCase(origin.substr(scheme.size()), host))
    return std::string();
  return "origin '" + LogEscape(origin) + "' is not this console's (cross-site request refused)";
}

}  // namespace cvbar::console_internal
