// The command line of every cvbar binary: one small layer over
// Boost.Program_options, so that all four behave the same.
//
//   --help (or -h)  prints Usage() on stdout, exit status 0;
//   a usage error   one line on stderr, exit status 2:
//                     cvbar-pose: --rect: '1,2,3' is not X,Y,W,H (see --help)
//                   (unknown option, missing or malformed value, an option
//                   given twice or to the wrong command, missing or extra
//                   arguments, a missing required option).
//
// Options are bound to fields of the program's plain options struct: the
// struct's initial values are the defaults, and its Check() does the range
// checks after parsing, for the command line and the config file alike. So
// adding an option is adding one line. The value parsers (ParseValue) are
// public for the same reason: a config loader can reuse them and name the
// field instead of the flag.
//
// Subcommands (`cvbar-pose get NAME --at NS`) have their own positional
// arguments and options; the program's own options are accepted before or
// after the command. Options must be spelled out (no prefix guessing) and
// given at most once, unless declared Repeatable() (each value then goes to
// the option's parser, in command-line order). A value may start with '-' (`--head -0.1,0,0.6`),
// but a known option is never taken as the value of the one before it.
//
//   struct Options { int frames = 1; std::optional<Eigen::Vector3d> head; };
//   Options o;
//   std::string name;
//   cli::CommandLine cl("cvbar-x", "Does x.");
//   cl.options()
//       .Value("frames", &o.frames, "N", "frames to render (default 1)")
//       .Value("head", &o.head, "X,Y,Z", "fixed head position, metres");
//   cl.AddCommand("get", "pose of one object").Arg("NAME", &name);
//   std::string command;
//   if (std::optional<int> exit = cl.ParseOrExit(argc, argv, &command)) return *exit;
//   if (Status s = o.Check(); !s.ok()) return cl.UsageError(s);
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar::cli {

// ---- Value parsers. The message says what is wrong with `text` without
// naming the option ("'1,2' is not X,Y,Z"); the caller prefixes "--flag: "
// or "file.yaml: field: ". The whole text must parse; *out is untouched on
// failure.

Status ParseValue(const std::string& text, int* out);      // decimal, int range
Status ParseValue(const std::string& text, int64_t* out);  // decimal
Status ParseValue(const std::string& text, double* out);   // finite
Status ParseValue(const std::string& text, std::string* out);
// "X,Y,Z": three finite numbers.
Status ParseValue(const std::string& text, Eigen::Vector3d* out);

// An image rectangle in pixels: "X,Y,W,H", X, Y >= 0, W, H >= 1, all <= 2^20.
struct Rect {
  int x = 0, y = 0, width = 1, height = 1;
};
Status ParseValue(const std::string& text, Rect* out);

// A TCP endpoint: "HOST:PORT" or "[IPv6]:PORT", port in [1, 65535].
struct HostPort {
  std::string host;
  int port = 0;
  std::string ToString() const;  // "127.0.0.1:7700", "[::1]:7700"
};
Status ParseValue(const std::string& text, HostPort* out);

template <typename T>
Status ParseValue(const std::string& text, std::optional<T>* out) {
  T v{};
  CVBAR_RETURN_IF_ERROR(ParseValue(text, &v));
  *out = std::move(v);
  return OkStatus();
}

// Applies --log-level (SetLogSpec): "debug", "info,net=debug".
Status ParseLogLevel(const std::string& text);

// Prints "program: message (see --help)" on stderr; returns 2, the exit
// status of every usage error.
int UsageError(const std::string& program, const Status& status);

// ---- Option lists: the program's own, and one per subcommand. Names are
// given without the dashes ("frames" is --frames). Each method returns the
// list, so declarations chain.
class OptionList {
 public:
  // Says what is wrong with the value text, or OK after storing it.
  using ParseFn = std::function<Status(const std::string& text)>;

  // --name without a value: sets *out to true, or calls `on`.
  OptionList& Flag(const std::string& name, bool* out, const std::string& help);
  OptionList& Flag(const std::string& name, std::function<void()> on, const std::string& help);
  // --name VALUE, parsed by ParseValue into *out (any type above).
  template <typename T>
  OptionList& Value(const std::string& name, T* out, const std::string& meta,
                    const std::string& help) {
    return Value(name, meta, help,
                 [out](const std::string& text) { return ParseValue(text, out); });
  }
  // --name VALUE with its own parser.
  OptionList& Value(const std::string& name, const std::string& meta, const std::string& help,
                    ParseFn parse);
  // Makes the option declared last required ("--out: required").
  OptionList& Required();
  // Lets the option declared last be given more than once
  // (`--set a=1 --set b=2`); its parser sees every value, in order.
  OptionList& Repeatable();
  // A required positional argument, in order ("NAME").
  OptionList& Arg(const std::string& meta, std::string* out);

 private:
  friend class CommandLine;
  struct Option {
    std::string name, meta, help;  // meta empty: a flag
    ParseFn parse;                 // flags get "" as text
    bool required = false;
    bool repeatable = false;
  };
  struct Positional {
    std::string meta;
    std::string* out;
  };
  const Option* Find(const std::string& name) const;

  std::string name_, summary_;  // subcommands only
  std::vector<Option> options_;
  std::vector<Positional> args_;
};

// A program's command line: its options and, optionally, its subcommands.
class CommandLine {
 public:
  // `about`: what the program does, printed under the usage line.
  CommandLine(std::string program, std::string about);

  // The program's own options (accepted before or after a subcommand).
  OptionList& options() { return options_; }
  // A subcommand; once there is one, the first argument must name one.
  OptionList& AddCommand(const std::string& name, const std::string& summary);

  struct Parsed {
    bool help = false;    // --help was given; nothing was bound
    std::string command;  // the subcommand; empty for a program without
  };
  // Parses argv (argv[0] is skipped) and stores the values through the
  // bindings, in command-line order. kInvalidArgument "--flag: what is wrong".
  Result<Parsed> Parse(int argc, const char* const* argv) const;
  // Parse() plus what every binary does alike: --help prints Usage() and
  // returns 0, an error prints UsageError() and returns 2; nullopt (and
  // *command set) when the program goes on.
  std::optional<int> ParseOrExit(int argc, const char* const* argv,
                                 std::string* command = nullptr) const;
  // UsageError(program(), status): for errors found after parsing (Check()).
  int UsageError(const Status& status) const;
  // The --help text: usage line, about, commands, options, exit status.
  std::string Usage() const;
  const std::string& program() const { return program_; }

 private:
  std::string program_, about_;
  OptionList options_;
  std::deque<OptionList> commands_;  // a deque: AddCommand's references stay valid
};

}  // namespace cvbar::cli
