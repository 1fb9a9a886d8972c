// The cvbar-trackd command line: options -> config -> Daemon::Run.
#include "server/trackd/trackd_cli.h"

#include <csignal>
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "server/base/cli.h"
#include "server/base/log.h"
#include "server/trackd/daemon.h"

namespace cvbar {

namespace {

std::atomic<Daemon*> g_daemon{nullptr};
void OnSignal(int) {
  if (Daemon* d = g_daemon.load()) d->Stop();
}

}  // namespace

int TrackdMain(int argc, char** argv) {
  InitLogFromEnv();
  // What the command line overrides in the config; unset: the config's value.
  struct {
    std::string config_path, bind, replay, token_file;
    std::optional<int> port;
    std::optional<int> console_port;
    std::optional<double> stats_interval_s;
    std::vector<std::string> settings;  // --set KEY=VALUE, in order
    bool print_config = false;
    bool print_config_table = false;
    bool check_config = false;
  } flags;
  RunOptions run;
  cli::CommandLine cl("cvbar-trackd",
                      "The tracking daemon. With no options it runs on the built-in synthetic\n"
                      "stereo rig and serves poses on 127.0.0.1:7700.");
  cl.options()
      .Value("config", &flags.config_path, "FILE",
             "YAML config file (default: the embedded default)")
      .Value("set", "KEY=VALUE",
             "set a key of the config table over the config file\n"
             "(--print-config-table lists them; repeatable), e.g.\n"
             "--set pipeline.motion.delta1=12",
             [&flags](const std::string& text) {
               flags.settings.push_back(text);
               return OkStatus();
             })
      .Repeatable()
      .Flag("print-config", &flags.print_config,
            "print the config in effect (the embedded default, or\n"
            "--config, with --set and the other flags over it) as\n"
            "YAML that --config reads back, and exit")
      .Flag("print-config-table", &flags.print_config_table,
            "print the README's markdown table of the config keys\n"
            "(from the option tables) and exit")
      .Flag("check-config", &flags.check_config,
            "read and check the config (and the flags over it), build\n"
            "the pipeline without starting it, print one line, exit 0/1")
      .Value("bind", &flags.bind, "ADDR", "address to listen on (default 127.0.0.1)")
      .Value("port", &flags.port, "N", "TCP port (default 7700; 0: any free port)")
      .Value("token-file", &flags.token_file, "FILE",
             "access tokens (network.token_file; needed with a non-loopback --bind)")
      .Value("console", &flags.console_port, "PORT",
             "serve the operator console in the browser on this port\n"
             "(console.enabled, console.port; 0: any free port)")
      .Flag("offline", &run.offline,
            "no server: run the pipeline as fast as possible until\nthe source ends")
      .Value("dump-poses", &run.dump_poses, "OUT.jsonl",
             "write one JSON line of poses per frame set to this file")
      .Value("record", &run.record, "FILE",
             "record the raw camera frame sets losslessly to this file")
      .Value("replay", &flags.replay, "FILE", "use a recording made with --record as the source")
      .Value("frames", &run.max_frames, "N",
             "stop after this many frame sets (default: no limit;\n"
             "--offline on the synthetic rig: 1000)")
      .Value("stats-interval", &flags.stats_interval_s, "S",
             "seconds between health lines (default 5; 0: none)")
      .Value("log-level", "SPEC", "error|warn|info|debug, or e.g. info,net=debug",
             cli::ParseLogLevel);
  if (std::optional<int> exit = cl.ParseOrExit(argc, argv)) return *exit;
  if (flags.print_config_table) {
    std::cout << ConfigTableMarkdown();
    return 0;
  }
  if (run.max_frames < 0) return cl.UsageError(InvalidArgument("--frames: must be >= 0"));

  Result<DaemonConfig> config = flags.config_path.empty() ? Result<DaemonConfig>(DefaultConfig())
                                                          : LoadConfig(flags.config_path);
  if (!config.ok()) {
    std::fprintf(stderr, "cvbar-trackd: %s\n", config.status().message().c_str());
    return 1;
  }
  // --set first: the flags that name one field win over it.
  if (Status s = ApplyConfigSettings(flags.settings, &*config); !s.ok()) return cl.UsageError(s);
  if (!flags.bind.empty()) config->network.bind_address = flags.bind;
  if (flags.port) config->network.port = *flags.port;
  if (!flags.token_file.empty()) config->network.token_file = flags.token_file;
  if (flags.stats_interval_s) config->stats_interval_s = *flags.stats_interval_s;
  if (flags.console_port) {
    config->console.enabled = true;
    config->console.port = *flags.console_port;
    if (Status c = config->console.Check(); !c.ok())
      return cl.UsageError(InvalidArgument("--console: " + c.message()));
  }
  if (!flags.replay.empty()) {
    config->source = SourceConfig{};
    config->source.kind = "recording";
    config->source.recording.path = flags.replay;
  }
  if (Status s = config->network.Check(); !s.ok())
    return cl.UsageError(InvalidArgument("--bind/--port/--token-file: " + s.message()));
  // The flag gets the config file's range (config_options.cc's table).
  if (Status s = CheckOptionFields("", *config); !s.ok())
    return cl.UsageError(InvalidArgument("--stats-interval: " + s.message()));
  if (flags.print_config) {
    std::cout << ConfigYaml(*config);
    return 0;
  }
  if (run.offline && config->source.kind == "synthetic" && run.max_frames == 0) {
    run.max_frames = 1000;  // the synthetic rig never ends on its own
  }
  const std::string where = config->path;
  const std::string kind = config->source.kind;
  const std::string serves = run.offline ? std::string("offline")
                                         : "would serve " + config->network.bind_address + ":" +
                                               std::to_string(config->network.port);
  // Create opens nothing: the source, the server and the sinks start in Run.
  Result<std::unique_ptr<Daemon>> daemon = Daemon::Create(*std::move(config), run);
  if (!daemon.ok()) {
    std::fprintf(stderr, "cvbar-trackd: %s\n", daemon.status().message().c_str());
    return 1;
  }
  if (flags.check_config) {
    std::printf("cvbar-trackd: %s: ok: source %s, %zu objects, %s\n", where.c_str(), kind.c_str(),
                (*daemon)->ListObjects().size(), serves.c_str());
    return 0;
  }
  g_daemon = daemon->get();
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  Status s = (*daemon)->Run();
  g_daemon = nullptr;
  if (!s.ok()) {
    std::fprintf(stderr, "cvbar-trackd: %s\n", s.message().c_str());
    return 1;
  }
  return 0;
}

}  // namespace cvbar
