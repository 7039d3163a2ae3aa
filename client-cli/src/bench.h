// `vlic bench`: end-to-end frame latency and rate of a running server, over one or more
// connections at once.
#pragma once

#include "ws_client.h"

#include <functional>
#include <string>

namespace CLI {
class App;
}

namespace vlic::cli {

struct BenchOptions {
  std::string sequence = "orbit";  // "orbit": the camera circles the box; "still": one view
  int frames = 60;                 // measured frames per client, [1, 100000]
  int warmup = 3;                  // frames per client sent first and not counted, [0, 10000]
  int clients = 1;                 // connections at once, one thread each, [1, 64]
  bool json = false;               // one JSON object on stdout instead of the summary
};

/// Adds the options of BenchOptions to `bench` (the view options are the caller's).
void add_bench_options(CLI::App& bench, BenchOptions& o);

/// Opens a greeted session with the view options applied. Called from one thread, once
/// per client, before any client starts.
using SessionFactory = std::function<Session()>;

/// Runs the benchmark and prints its figures; returns the process exit code. Connection,
/// server and protocol failures of any client are thrown as ConnectError, ServerError
/// and ProtocolViolation, as by WsClient.
int run_bench(const BenchOptions& o, const SessionFactory& open);

}  // namespace vlic::cli
