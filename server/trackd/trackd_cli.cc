// The cvbar-trackd command line: options -> config -> Daemon::Run.
#include <boost/program_options.hpp>
#include <csignal>
#include <cstdio>
#include <iostream>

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
  namespace po = boost::program_options;
  InitLogFromEnv();
  po::options_description desc(
      "cvbar-trackd: the tracking daemon.\n"
      "With no options it runs on the built-in synthetic stereo rig and serves\n"
      "poses on 127.0.0.1:7700.\n\nOptions");
  std::string config_path, bind, dump, record, log_spec, replay;
  int port = -1;
  int64_t frames = 0;
  double stats_interval = -1;
  desc.add_options()("help,h", "print this help and exit")(
      "config", po::value(&config_path), "YAML config file (default: the embedded default)")(
      "print-config", "print the embedded default config and exit")(
      "bind", po::value(&bind), "address to listen on (default 127.0.0.1)")(
      "port", po::value(&port), "TCP port (default 7700; 0: any free port)")(
      "offline", "no server: run the pipeline as fast as possible until the source ends")(
      "dump-poses", po::value(&dump), "write one JSON line of poses per frame set to this file")(
      "record", po::value(&record), "record the raw camera frame sets losslessly to this file")(
      "replay", po::value(&replay), "use a recording made with --record as the source")(
      "frames", po::value(&frames), "stop after this many frame sets (default: no limit)")(
      "stats-interval", po::value(&stats_interval),
      "seconds between health lines (default 5; 0: none)")(
      "log-level", po::value(&log_spec), "error|warn|info|debug, or e.g. info,net=debug");
  po::variables_map vm;
  try {
    po::store(po::parse_command_line(argc, argv, desc), vm);
    po::notify(vm);
  } catch (const po::error& e) {
    std::fprintf(stderr, "cvbar-trackd: %s (see --help)\n", e.what());
    return 2;
  }
  if (vm.count("help")) {
    std::cout << desc << "\n";
    return 0;
  }
  if (vm.count("print-config")) {
    std::cout << EmbeddedDefaultConfigYaml();
    return 0;
  }
  if (!log_spec.empty() && !SetLogSpec(log_spec)) {
    std::fprintf(stderr, "cvbar-trackd: --log-level: invalid level '%s'\n", log_spec.c_str());
    return 2;
  }
  Result<DaemonConfig> config =
      config_path.empty() ? Result<DaemonConfig>(DefaultConfig()) : LoadConfig(config_path);
  if (!config.ok()) {
    std::fprintf(stderr, "cvbar-trackd: %s\n", config.status().message().c_str());
    return 1;
  }
  if (!bind.empty()) config->network.bind_address = bind;
  if (port >= 0) config->network.port = port;
  if (stats_interval >= 0) config->stats_interval_s = stats_interval;
  if (!replay.empty()) {
    config->source = SourceConfig{};
    config->source.kind = "recording";
    config->source.recording.path = replay;
  }
  if (Status s = config->network.Check(); !s.ok()) {
    std::fprintf(stderr, "cvbar-trackd: --bind/--port: %s\n", s.message().c_str());
    return 2;
  }
  RunOptions run;
  run.offline = vm.count("offline") > 0;
  run.dump_poses = dump;
  run.record = record;
  run.max_frames = frames;
  if (run.offline && config->source.kind == "synthetic" && run.max_frames == 0) {
    run.max_frames = 1000;  // the synthetic rig never ends on its own
  }
  Result<std::unique_ptr<Daemon>> daemon = Daemon::Create(*std::move(config), run);
  if (!daemon.ok()) {
    std::fprintf(stderr, "cvbar-trackd: %s\n", daemon.status().message().c_str());
    return 1;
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
