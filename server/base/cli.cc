#include "server/base/cli.h"

#include <algorithm>
#include <boost/program_options.hpp>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <sstream>

#include "server/base/log.h"

namespace cvbar::cli {
namespace {

namespace po = boost::program_options;

std::string Quoted(const std::string& text) { return "'" + text + "'"; }

// std::from_chars over the whole text: no locale, no leading blanks; a
// leading '+' is allowed as people write it.
template <typename T>
bool FromChars(const std::string& text, T* out) {
  const char* begin = text.data();
  const char* end = begin + text.size();
  if (begin != end && *begin == '+') {
    ++begin;
    if (begin == end || *begin == '-') return false;  // "+-1"
  }
  T v{};
  const auto [ptr, ec] = std::from_chars(begin, end, v);
  if (ec != std::errc() || ptr != end) return false;
  *out = v;
  return true;
}

std::vector<std::string> Split(const std::string& text, char sep) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream in(text);
  while (std::getline(in, part, sep)) parts.push_back(part);
  if (!text.empty() && text.back() == sep) parts.push_back("");  // "1,2," has 3 parts
  return parts;
}

// Long options only (plus -h), each spelled out in full: a typo is an error,
// never a guess at the option it resembles.
constexpr int kStyle =
    po::command_line_style::default_style & ~po::command_line_style::allow_guessing;

// "--frob=3" -> "--frob".
std::string OptionName(const po::error_with_option_name& e) {
  std::string name = e.get_option_name();
  return name.substr(0, name.find('='));
}

// Tokenises with Boost; a syntax error comes back naming the option.
Result<std::vector<po::option>> Tokenise(const std::vector<std::string>& args,
                                         const po::options_description& all) {
  try {
    return po::command_line_parser(args).options(all).style(kStyle).run().options;
  } catch (const po::unknown_option& e) {
    return InvalidArgument(OptionName(e) + ": unknown option");
  } catch (const po::invalid_command_line_syntax& e) {
    switch (e.kind()) {
      case po::invalid_command_line_syntax::missing_parameter:
      case po::invalid_command_line_syntax::empty_adjacent_parameter:
        return InvalidArgument(OptionName(e) + ": needs a value");
      case po::invalid_command_line_syntax::extra_parameter:
        return InvalidArgument(OptionName(e) + ": takes no value");
      default:
        return InvalidArgument(e.what());
    }
  } catch (const std::exception& e) {
    return InvalidArgument(e.what());
  }
}

// "--height" or "--height=3" or "-h", where --height is declared.
bool IsKnownOption(const std::string& text, const std::map<std::string, bool>& declared) {
  if (text == "-h") return true;
  if (text.rfind("--", 0) != 0) return false;
  return declared.count(text.substr(2, text.find('=') - 2)) > 0;
}

// "  --connect HOST:PORT  help", the help's further lines under its first.
void AppendOption(std::string* out, size_t indent, const std::string& label,
                  const std::string& help, size_t column) {
  std::string line(indent, ' ');
  line += label;
  if (line.size() + 2 > column) {
    *out += line + "\n";
    line.assign(column, ' ');
  } else {
    line.resize(column, ' ');
  }
  for (const std::string& h : Split(help, '\n')) {
    *out += line + h + "\n";
    line.assign(column, ' ');
  }
}

std::string Label(const std::string& name, const std::string& meta) {
  return "--" + name + (meta.empty() ? "" : " " + meta);
}

}  // namespace

// ---- value parsers

Status ParseValue(const std::string& text, int* out) {
  if (!FromChars(text, out)) return InvalidArgument(Quoted(text) + " is not an integer");
  return OkStatus();
}

Status ParseValue(const std::string& text, int64_t* out) {
  if (!FromChars(text, out)) return InvalidArgument(Quoted(text) + " is not an integer");
  return OkStatus();
}

Status ParseValue(const std::string& text, double* out) {
  double v = 0;
  if (!FromChars(text, &v) || !std::isfinite(v))
    return InvalidArgument(Quoted(text) + " is not a number");
  *out = v;
  return OkStatus();
}

Status ParseValue(const std::string& text, std::string* out) {
  *out = text;
  return OkStatus();
}

Status ParseValue(const std::string& text, Eigen::Vector3d* out) {
  const std::vector<std::string> parts = Split(text, ',');
  Eigen::Vector3d v;
  bool ok = parts.size() == 3;
  for (int i = 0; ok && i < 3; ++i) ok = ParseValue(parts[i], &v[i]).ok();
  if (!ok) return InvalidArgument(Quoted(text) + " is not X,Y,Z");
  *out = v;
  return OkStatus();
}

Status ParseValue(const std::string& text, Rect* out) {
  constexpr int kMax = 1 << 20;
  const std::vector<std::string> parts = Split(text, ',');
  int v[4] = {};
  bool ok = parts.size() == 4;
  for (int i = 0; ok && i < 4; ++i) {
    ok = ParseValue(parts[i], &v[i]).ok() && v[i] >= (i < 2 ? 0 : 1) && v[i] <= kMax;
  }
  if (!ok) return InvalidArgument(Quoted(text) + " is not X,Y,W,H (pixels, W and H >= 1)");
  *out = Rect{v[0], v[1], v[2], v[3]};
  return OkStatus();
}

std::string HostPort::ToString() const {
  const bool v6 = host.find(':') != std::string::npos;
  return (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
}

Status ParseValue(const std::string& text, HostPort* out) {
  const size_t colon = text.rfind(':');
  std::string host = colon == std::string::npos ? "" : text.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']')
    host = host.substr(1, host.size() - 2);
  if (host.empty()) return InvalidArgument(Quoted(text) + " is not HOST:PORT");
  int port = 0;
  if (!ParseValue(text.substr(colon + 1), &port).ok() || port < 1 || port > 65535)
    return InvalidArgument(Quoted(text) + ": the port must be in [1, 65535]");
  *out = HostPort{std::move(host), port};
  return OkStatus();
}

Status ParseLogLevel(const std::string& text) {
  if (!SetLogSpec(text))
    return InvalidArgument(Quoted(text) +
                           " is not a log level (error|warn|info|debug, or "
                           "e.g. info,net=debug)");
  return OkStatus();
}

// ---- OptionList

OptionList& OptionList::Flag(const std::string& name, bool* out, const std::string& help) {
  return Flag(
      name, [out] { *out = true; }, help);
}

OptionList& OptionList::Flag(const std::string& name, std::function<void()> on,
                             const std::string& help) {
  CVBAR_CHECK(Find(name) == nullptr && name != "help");
  options_.push_back({name, "", help, [on = std::move(on)](const std::string&) {
                        on();
                        return OkStatus();
                      }});
  return *this;
}

OptionList& OptionList::Value(const std::string& name, const std::string& meta,
                              const std::string& help, ParseFn parse) {
  CVBAR_CHECK(Find(name) == nullptr && name != "help" && !meta.empty());
  options_.push_back({name, meta, help, std::move(parse)});
  return *this;
}

OptionList& OptionList::Required() {
  CVBAR_CHECK(!options_.empty());
  options_.back().required = true;
  return *this;
}

OptionList& OptionList::Repeatable() {
  CVBAR_CHECK(!options_.empty());
  options_.back().repeatable = true;
  return *this;
}

OptionList& OptionList::Arg(const std::string& meta, std::string* out) {
  args_.push_back({meta, out});
  return *this;
}

const OptionList::Option* OptionList::Find(const std::string& name) const {
  for (const Option& o : options_)
    if (o.name == name) return &o;
  return nullptr;
}

// ---- CommandLine

CommandLine::CommandLine(std::string program, std::string about)
    : program_(std::move(program)), about_(std::move(about)) {}

OptionList& CommandLine::AddCommand(const std::string& name, const std::string& summary) {
  CVBAR_CHECK(options_.args_.empty());  // program arguments or commands, not both
  OptionList& c = commands_.emplace_back();
  c.name_ = name;
  c.summary_ = summary;
  return c;
}

Result<CommandLine::Parsed> CommandLine::Parse(int argc, const char* const* argv) const {
  // Boost sees every option of every command, once: it finds the syntax
  // errors; which command an option belongs to is checked below.
  po::options_description all;
  all.add_options()("help,h", "");
  std::map<std::string, bool> takes_value = {{"help", false}};
  auto declare = [&](const OptionList& list, bool global) {
    for (const OptionList::Option& o : list.options_) {
      auto [it, fresh] = takes_value.emplace(o.name, !o.meta.empty());
      if (!fresh) {
        // Commands may share a name, with the same shape; the program's own
        // options are unique.
        CVBAR_CHECK(!global && it->second == !o.meta.empty() && options_.Find(o.name) == nullptr);
        continue;
      }
      if (o.meta.empty())
        all.add_options()(o.name.c_str(), "");
      else
        all.add_options()(o.name.c_str(), po::value<std::string>(), "");
    }
  };
  declare(options_, true);
  for (const OptionList& c : commands_) declare(c, false);

  CVBAR_ASSIGN_OR_RETURN(
      const std::vector<po::option> tokens,
      Tokenise(std::vector<std::string>(argv + std::min(argc, 1), argv + argc), all));
  Parsed parsed;
  std::vector<std::string> positional;
  for (const po::option& t : tokens) {
    if (t.string_key == "help") {
      parsed.help = true;
      return parsed;
    }
    if (t.string_key.empty()) positional.push_back(t.value.at(0));
  }

  const OptionList* command = nullptr;
  if (!commands_.empty()) {
    if (positional.empty()) return InvalidArgument("missing command");
    for (const OptionList& c : commands_)
      if (c.name_ == positional.front()) command = &c;
    if (!command) return InvalidArgument(Quoted(positional.front()) + ": unknown command");
    parsed.command = command->name_;
    positional.erase(positional.begin());
  }
  const std::string where = command ? command->name_ + ": " : "";

  // Which list each option belongs to, before anything is stored.
  struct Bound {
    const OptionList::Option* option;
    std::string text;
  };
  std::vector<Bound> bound;
  std::set<std::string> seen;
  for (const po::option& t : tokens) {
    if (t.string_key.empty()) continue;
    const std::string flag = "--" + t.string_key;
    const OptionList::Option* o = command ? command->Find(t.string_key) : nullptr;
    if (!o) o = options_.Find(t.string_key);
    if (!o) return InvalidArgument(flag + ": not an option of " + Quoted(command->name_));
    if (!seen.insert(o->name).second && !o->repeatable)
      return InvalidArgument(flag + ": given more than once");
    std::string text = o->meta.empty() ? "" : t.value.at(0);
    // "--width --height 3": Boost would take "--height" as the width.
    if (t.original_tokens.size() == 2 && IsKnownOption(text, takes_value))
      return InvalidArgument(flag + ": needs a value");
    bound.push_back({o, std::move(text)});
  }
  for (const OptionList* list : {command, &options_}) {
    if (!list) continue;
    for (const OptionList::Option& o : list->options_) {
      if (o.required && !seen.count(o.name))
        return InvalidArgument("--" + o.name + ": required" +
                               (list == command ? " by " + Quoted(command->name_) : ""));
    }
  }
  const OptionList& with_args = command ? *command : options_;
  if (positional.size() < with_args.args_.size())
    return InvalidArgument(where + "missing " + with_args.args_[positional.size()].meta);
  if (positional.size() > with_args.args_.size())
    return InvalidArgument(where + "unexpected argument " +
                           Quoted(positional[with_args.args_.size()]));

  for (const Bound& b : bound) {
    if (Status s = b.option->parse(b.text); !s.ok())
      return InvalidArgument("--" + b.option->name + ": " + s.message());
  }
  for (size_t i = 0; i < positional.size(); ++i) *with_args.args_[i].out = positional[i];
  return parsed;
}

std::optional<int> CommandLine::ParseOrExit(int argc, const char* const* argv,
                                            std::string* command) const {
  Result<Parsed> parsed = Parse(argc, argv);
  if (!parsed.ok()) return UsageError(parsed.status());
  if (parsed->help) {
    std::fputs(Usage().c_str(), stdout);
    return 0;
  }
  if (command) *command = parsed->command;
  return std::nullopt;
}

int UsageError(const std::string& program, const Status& status) {
  std::fprintf(stderr, "%s: %s (see --help)\n", program.c_str(), status.message().c_str());
  return 2;
}

int CommandLine::UsageError(const Status& status) const {
  return cli::UsageError(program_, status);
}

std::string CommandLine::Usage() const {
  constexpr size_t kMaxColumn = 30;
  size_t column = 0;
  auto widen = [&](size_t indent, const std::string& label) {
    if (indent + label.size() + 2 <= kMaxColumn)
      column = std::max(column, indent + label.size() + 2);
  };
  auto command_label = [](const OptionList& c) {
    std::string label = c.name_;
    for (const auto& a : c.args_) label += " " + a.meta;
    return label;
  };
  for (const OptionList& c : commands_) {
    widen(2, command_label(c));
    for (const auto& o : c.options_) widen(4, Label(o.name, o.meta));
  }
  for (const auto& o : options_.options_) widen(2, Label(o.name, o.meta));
  auto help = [](const OptionList::Option& o) {
    return o.help + (o.required ? " (required)" : "");
  };

  std::string out = "usage: " + program_;
  if (!commands_.empty()) {
    out += " COMMAND [ARGS] [options]\n";
  } else {
    out += " [options]";
    for (const auto& a : options_.args_) out += " " + a.meta;
    out += "\n";
  }
  out += "\n" + about_ + "\n";
  if (!commands_.empty()) {
    out += "\ncommands:\n";
    for (const OptionList& c : commands_) {
      AppendOption(&out, 2, command_label(c), c.summary_, column);
      for (const auto& o : c.options_)
        AppendOption(&out, 4, Label(o.name, o.meta), help(o), column);
    }
  }
  out += "\noptions:\n";
  for (const auto& o : options_.options_)
    AppendOption(&out, 2, Label(o.name, o.meta), help(o), column);
  AppendOption(&out, 2, "-h, --help", "print this help and exit", column);
  out += "\nexit status: 0 ok, 1 failed, 2 bad usage\n";
  return out;
}

}  // namespace cvbar::cli
