// csslam_server: the server role as its own process, one session per device.

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <thread>

#include <gflags/gflags.h>
#include <glog/logging.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include "apps/flag_checks.h"
#include "apps/tool.h"
#include "net/admission.h"
#include "net/directory_lock.h"
#include "net/host_port.h"
#include "net/offload_service.h"
#include "net/postgres_step_log.h"

DEFINE_string(listen, "127.0.0.1:50051",
              "HOST:PORT or [IPV6]:PORT to listen on, PORT in [0, 65535] (0: any free port, "
              "printed on stdout); a port another process listens on is refused");
DEFINE_double(link_delay_s, 0.0,
              "hold every message down this long before sending it (a slow link)");
DEFINE_double(keepalive_s, 0.5, "send a keepalive when nothing went down this long (s)");
DEFINE_double(stream_timeout_s, 5.0, "end a device's stream when it is silent this long (s)");
DEFINE_int32(max_sessions, 64, "devices served at once");
DEFINE_int32(max_streams, 256,
             "streams served at once (each holds a thread); when full, a new stream ends the "
             "oldest one that has not said Hello yet, or is refused");
DEFINE_double(hello_timeout_s, 5.0,
              "end a stream whose Hello has not been accepted within this long (s)");
DEFINE_double(session_idle_s, 3600.0,
              "close a session that has had no stream this long (s), as on a goodbye: its map "
              "exported, its log removed once the export is durable (kept without "
              "--export_dir) (0: never)");
DEFINE_int32(max_outbound, 256, "messages queued per device before the oldest summary drops");
DEFINE_int32(catch_up_lag_steps, 20,
             "steps this far behind the newest received are a resent history (catch-up)");
DEFINE_int32(catch_up_chunk_steps, 10, "catch-up: steps integrated per back-end cycle");
DEFINE_int32(summary_hold_steps, 0,
             "a fixed server time in steps, for reproducible comparisons: hold the summary "
             "and loop-closure package of step s until the device has sent step s + N - 1, "
             "so that it applies them at its step s + N (unless later still) whatever the "
             "machine's load; 0: send each when ready (N in [0, 1000])");
DEFINE_int32(max_message_mb, 1, "largest message a device may send (MB): a step is a few kB, a "
             "landmark step tens of kB; gRPC holds a refused message's bytes a while");
DEFINE_string(wal_dir, "",
              "write-ahead log directory (DEVICE_ID.wal per session): every step is logged "
              "before it is acknowledged, and sessions are restored from it on start; "
              "\"\": no log, acknowledgements are volatile. One server per directory: it "
              "holds DIR/csslam_server.lock (flock) while it runs");
DEFINE_string(wal, "",
              "where the write-ahead logs go: file:DIR (the same as --wal_dir=DIR, the "
              "default backend) or a PostgreSQL database, postgresql://USER@HOST:PORT/DB "
              "(a libpq URI; or postgresql:KEY=VALUE ... as libpq's key=value string), shared "
              "by a fleet of servers: a session is restored on whichever server its device "
              "reaches, one server owning it at a time (README, \"Deploying a fleet\")");
DEFINE_double(drain_s, 5.0,
              "on SIGUSR1 (drain): the gRPC health service reports NOT_SERVING at once, so "
              "that a load balancer takes this server out of its rotation; this long after, "
              "the server stops as on SIGTERM (its devices reconnect through the balancer)");
DEFINE_string(fsync, "always",
              "with --wal_dir: always (fdatasync before each acknowledgement: survives a "
              "power cut) or never (survives a crash of the server, not of the machine)");
DEFINE_string(export_dir, "",
              "write each session's map here (DEVICE_ID.g2o and DEVICE_ID.map) on SIGTERM "
              "or SIGINT, and when its device says goodbye");
DEFINE_string(import_dir, "",
              "on start, load the maps (DEVICE_ID.g2o + DEVICE_ID.map) saved here as "
              "sessions, for devices without a write-ahead log");
// Admission (README, "Admission").
DEFINE_string(tokens_file, "",
              "admit only the devices listed here, lines DEVICE_ID TOKEN ('#' comments); "
              "without it any device is admitted and --listen must be a loopback address");
// Shared maps (docs/shared_maps.md, "On the network").
DEFINE_string(maps_file, "",
              "shared maps: lines NAME DEVICE_ID[,DEVICE_ID...] [INTER_DEVICE_FILE] ('#' "
              "comments; a relative file is relative to this file's folder); a listed device "
              "joins its map (csslam_device --map=NAME) instead of a session of its own, "
              "device i of the map being the i-th id; logs with --wal_dir only");
DEFINE_string(tls_cert, "", "PEM certificate chain of this server: serve over TLS");
DEFINE_string(tls_key, "", "PEM private key of --tls_cert");

namespace {

std::atomic<bool> g_stop{false};
std::atomic<bool> g_drain{false};
// After the sessions are saved, gRPC's own shutdown gets this long (s).
constexpr int kGrpcStopS = 8;
// gRPC threads beyond --max_streams (its pollers, calls refused by the gate).
constexpr int kSpareGrpcThreads = 16;

void OnSignal(int) { g_stop = true; }
void OnDrain(int) { g_drain = true; }

// --wal (and --wal_dir) as the service's log options. 0, or the exit code after a
// message on stderr: 2 for a malformed flag, 1 for a database that cannot be reached.
int SetUpLog(csslam::OffloadServiceOptions* options) {
  const std::string& wal = FLAGS_wal;
  if (wal.empty()) return 0;
  if (!FLAGS_wal_dir.empty()) {
    std::cerr << "csslam_server: --wal and --wal_dir: give one\n";
    return 2;
  }
  if (wal.rfind("file:", 0) == 0 && wal.size() > 5) {
    FLAGS_wal_dir = wal.substr(5);
    options->wal_dir = FLAGS_wal_dir;
    return 0;
  }
  csslam::PostgresLogOptions pg;
  if (wal.rfind("postgresql://", 0) == 0 || wal.rfind("postgres://", 0) == 0) {
    pg.conninfo = wal;
  } else if (wal.rfind("postgresql:", 0) == 0 && wal.size() > 11) {
    pg.conninfo = wal.substr(11);
  } else {
    std::cerr << "csslam_server: --wal=" << csslam::RedactConninfo(wal)
              << ": expected file:DIR, postgresql://... or postgresql:KEY=VALUE ...\n";
    return 2;
  }
  std::unique_ptr<csslam::PostgresLogStore> store;
  const csslam::Status connected = csslam::PostgresLogStore::Connect(pg, &store);
  if (!connected.ok()) {
    std::cerr << "csslam_server: --wal: " << connected.message() << "\n";
    return 1;
  }
  LOG(INFO) << "csslam_server: session logs in " << store->where();
  options->log_store = std::move(store);
  return 0;
}

bool ReadFile(const std::string& path, std::string* text) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  *text = out.str();
  return in.good() || in.eof();
}

// Who may connect and how (--tokens_file, --tls_cert/--tls_key, the loopback rule):
// the service's token table and the port's credentials. 0, or the exit code after a
// message on stderr.
int SetUpAdmission(csslam::OffloadServiceOptions* options,
                   std::shared_ptr<grpc::ServerCredentials>* credentials) {
  const bool loopback = csslam::IsLoopbackAddress(FLAGS_listen);
  if (FLAGS_tokens_file.empty()) {
    if (!loopback) {
      std::cerr << "csslam_server: --listen=" << FLAGS_listen
                << " is not a loopback address; without --tokens_file any device is "
                   "admitted, so the server listens only on 127.0.0.0/8, [::1] or localhost\n";
      return 2;
    }
  } else {
    auto tokens = std::make_shared<csslam::TokenTable>();
    const csslam::Status status = csslam::TokenTable::Read(FLAGS_tokens_file, tokens.get());
    if (!status.ok()) {
      std::cerr << "csslam_server: --tokens_file: " << status.message() << "\n";
      return 2;
    }
    namespace fs = std::filesystem;
    std::error_code error;
    const fs::perms perms = fs::status(FLAGS_tokens_file, error).permissions();
    if (!error && (perms & (fs::perms::group_all | fs::perms::others_all)) != fs::perms::none) {
      LOG(WARNING) << "csslam_server: " << FLAGS_tokens_file
                   << " can be read by other users (chmod 600 it)";
    }
    LOG(INFO) << "csslam_server: " << tokens->size() << " device tokens from "
              << FLAGS_tokens_file;
    options->tokens = std::move(tokens);
  }
  if (FLAGS_tls_cert.empty() != FLAGS_tls_key.empty()) {
    std::cerr << "csslam_server: --tls_cert and --tls_key go together\n";
    return 2;
  }
  if (FLAGS_tls_cert.empty()) {
    *credentials = grpc::InsecureServerCredentials();
    if (options->tokens != nullptr && !loopback) {
      LOG(WARNING) << "csslam_server: tokens travel unencrypted to " << FLAGS_listen
                   << " (no --tls_cert): anyone on the path can read and reuse them";
    }
    return 0;
  }
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  if (!ReadFile(FLAGS_tls_cert, &pair.cert_chain) || pair.cert_chain.empty()) {
    std::cerr << "csslam_server: --tls_cert: cannot read " << FLAGS_tls_cert << "\n";
    return 2;
  }
  if (!ReadFile(FLAGS_tls_key, &pair.private_key) || pair.private_key.empty()) {
    std::cerr << "csslam_server: --tls_key: cannot read " << FLAGS_tls_key << "\n";
    return 2;
  }
  grpc::SslServerCredentialsOptions ssl;
  ssl.pem_key_cert_pairs.push_back(std::move(pair));
  *credentials = grpc::SslServerCredentials(ssl);
  return 0;
}

int Run() {
  if (!(FLAGS_link_delay_s >= 0.0) || !(FLAGS_keepalive_s > 0.0) ||
      !(FLAGS_stream_timeout_s > FLAGS_keepalive_s) || FLAGS_max_sessions < 1 ||
      FLAGS_max_outbound < 1 || FLAGS_catch_up_lag_steps < 0 || FLAGS_catch_up_chunk_steps < 1 ||
      FLAGS_max_message_mb < 1 || FLAGS_max_message_mb > 1024) {
    std::cerr << "csslam_server: need --link_delay_s >= 0, --keepalive_s > 0, "
                 "--stream_timeout_s > --keepalive_s, --max_sessions >= 1, "
                 "--max_outbound >= 1, --catch_up_lag_steps >= 0, --catch_up_chunk_steps >= 1, "
                 "--max_message_mb in [1, 1024]\n";
    return 2;
  }
  if (FLAGS_summary_hold_steps < 0 || FLAGS_summary_hold_steps > 1000) {
    std::cerr << "csslam_server: --summary_hold_steps must be in [0, 1000]\n";
    return 2;
  }
  if (FLAGS_max_streams < 1 || FLAGS_max_streams > 100000) {
    std::cerr << "csslam_server: --max_streams must be in [1, 100000]\n";
    return 2;
  }
  if (!(FLAGS_hello_timeout_s > 0.0) || FLAGS_hello_timeout_s > 3600.0) {
    std::cerr << "csslam_server: --hello_timeout_s must be in (0, 3600]\n";
    return 2;
  }
  if (!(FLAGS_session_idle_s >= 0.0) || !std::isfinite(FLAGS_session_idle_s)) {
    std::cerr << "csslam_server: --session_idle_s must be finite and >= 0 (0: never)\n";
    return 2;
  }
  std::string listen_host;
  int listen_port = 0;
  if (const csslam::Status parsed =
          csslam::ParseHostPort(FLAGS_listen, 0, &listen_host, &listen_port);
      !parsed.ok()) {
    std::cerr << "csslam_server: --listen: " << parsed.message() << "\n";
    return 2;
  }
  csslam::OffloadServiceOptions options;
  options.session.link_delay_s = FLAGS_link_delay_s;
  options.session.max_outbound = FLAGS_max_outbound;
  options.session.catch_up_lag_steps = FLAGS_catch_up_lag_steps;
  options.session.catch_up_chunk_steps = FLAGS_catch_up_chunk_steps;
  options.session.summary_hold_steps = FLAGS_summary_hold_steps;
  options.keepalive_s = FLAGS_keepalive_s;
  options.stream_timeout_s = FLAGS_stream_timeout_s;
  options.max_sessions = FLAGS_max_sessions;
  options.max_streams = FLAGS_max_streams;
  options.hello_timeout_s = FLAGS_hello_timeout_s;
  options.session_idle_s = FLAGS_session_idle_s;
  options.wal_dir = FLAGS_wal_dir;
  options.export_dir = FLAGS_export_dir;
  if (!(FLAGS_drain_s >= 0.0) || FLAGS_drain_s > 3600.0) {
    std::cerr << "csslam_server: --drain_s must be in [0, 3600]\n";
    return 2;
  }
  if (const int code = SetUpLog(&options); code != 0) return code;
  if (!FLAGS_maps_file.empty()) {
    if (options.log_store != nullptr) {
      std::cerr << "csslam_server: --maps_file: shared maps keep their logs in files "
                   "(--wal_dir or --wal=file:DIR), not in a database\n";
      return 2;
    }
    auto maps = std::make_shared<csslam::MapTable>();
    const csslam::Status read = csslam::MapTable::Read(FLAGS_maps_file, maps.get());
    if (!read.ok()) {
      std::cerr << "csslam_server: --maps_file: " << read.message() << "\n";
      return 2;
    }
    LOG(INFO) << "csslam_server: " << maps->maps().size() << " shared maps from "
              << FLAGS_maps_file;
    options.maps = std::move(maps);
  }
  const csslam::Status fsync = csslam::ParseFsyncPolicy(FLAGS_fsync, &options.fsync);
  if (!fsync.ok()) {
    std::cerr << "csslam_server: " << fsync.message() << "\n";
    return 2;
  }
  std::shared_ptr<grpc::ServerCredentials> credentials;
  if (const int code = SetUpAdmission(&options, &credentials); code != 0) return code;
  // Before the logs are read (recovery cuts damaged ones): one server per log folder.
  std::unique_ptr<csslam::DirectoryLock> wal_lock;
  if (!FLAGS_wal_dir.empty()) {
    bool held = false;
    const csslam::Status locked =
        csslam::DirectoryLock::Acquire(FLAGS_wal_dir, &wal_lock, &held);
    if (!locked.ok()) {
      // Held by another server: a usage error, as a port in use; else an I/O failure.
      std::cerr << "csslam_server: --wal_dir: " << locked.message() << "\n";
      return held ? 2 : 1;
    }
  }
  csslam::OffloadService service(options);
  csslam::RecoverySummary recovered;
  const csslam::Status recovery = service.Recover(FLAGS_import_dir, &recovered);
  if (!recovery.ok()) {
    std::cerr << "csslam_server: " << recovery.message() << "\n";
    return 1;
  }
  if (options.log_store == nullptr && (!FLAGS_wal_dir.empty() || !FLAGS_import_dir.empty())) {
    LOG(INFO) << "csslam_server: restored " << recovered.sessions << " sessions, "
              << recovered.steps << " steps (" << recovered.cut_tails << " torn log ends cut, "
              << recovered.unreadable_logs << " unusable logs set aside, "
              << recovered.imported_maps << " maps imported; " << recovered.shared_maps
              << " shared maps, " << recovered.shared_map_steps << " steps)";
  }

  // The standard gRPC health service (grpc.health.v1.Health), for load balancers:
  // SERVING until a drain (SIGUSR1).
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(FLAGS_listen, credentials, &port);
  builder.RegisterService(&service);
  // gRPC sets SO_REUSEPORT by default: a second server on a port in use would listen
  // too and take half the connections.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // gRPC's own threads (one per call in progress) are bounded too: beyond them a new
  // call is answered RESOURCE_EXHAUSTED at once, which a device retries. The gate
  // (--max_streams) ends idle streams before this is reached.
  grpc::ResourceQuota quota("csslam_server");
  quota.SetMaxThreads(FLAGS_max_streams + kSpareGrpcThreads);
  builder.SetResourceQuota(quota);
  // A step is a few kB; a hostile peer's 1 GB message is refused by gRPC before it is
  // buffered whole.
  builder.SetMaxReceiveMessageSize(FLAGS_max_message_mb << 20);
  builder.SetMaxSendMessageSize(64 << 20);
  // Accept the devices' transport keepalives (10 s) without calling them abusive.
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 5000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  // Transport keepalive of our own: a device that stopped reading (a Write blocked on
  // flow control) is found within 15 s even though the stream's own check waits on it.
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 5000);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    const std::string problem = csslam::BindProblem(listen_host, listen_port);
    if (!problem.empty()) {
      std::cerr << "csslam_server: --listen=" << FLAGS_listen << ": " << problem << "\n";
      return 2;
    }
    std::cerr << "csslam_server: cannot listen on " << FLAGS_listen
              << (FLAGS_tls_cert.empty() ? "" : " (or --tls_cert/--tls_key are not a PEM pair)")
              << "\n";
    return 1;
  }
  const std::string host = FLAGS_listen.substr(0, FLAGS_listen.rfind(':'));
  std::printf("csslam_server: listening on %s:%d\n", host.c_str(), port);
  std::fflush(stdout);

  struct sigaction action = {};
  action.sa_handler = OnSignal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  struct sigaction drain = {};
  drain.sa_handler = OnDrain;
  sigemptyset(&drain.sa_mask);
  sigaction(SIGUSR1, &drain, nullptr);
  auto stop_at = std::chrono::steady_clock::time_point::max();
  while (!g_stop && std::chrono::steady_clock::now() < stop_at) {
    if (g_drain && stop_at == std::chrono::steady_clock::time_point::max()) {
      server->GetHealthCheckService()->SetServingStatus(false);
      service.Drain();
      LOG(INFO) << "csslam_server: draining (SIGUSR1): health NOT_SERVING, new streams told "
                << "to retry, " << (options.log_store != nullptr
                                         ? "each session handed over as its stream ends, "
                                         : "")
                << "stopping in " << FLAGS_drain_s << " s (--drain_s)";
      stop_at = std::chrono::steady_clock::now() +
                std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                    std::chrono::duration<double>(FLAGS_drain_s));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }

  LOG(INFO) << "csslam_server: shutting down";
  service.Shutdown();  // ends every stream, stops every session, exports every map
  // gRPC's own shutdown is bounded here whatever the streams do: the maps and logs
  // are on disk by now, so a gRPC that does not finish is left behind.
  std::atomic<bool> stopped{false};
  std::thread grpc_stop([&] {
    server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    server->Wait();
    stopped = true;
  });
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(kGrpcStopS);
  while (!stopped && std::chrono::steady_clock::now() < give_up) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (!stopped) {
    std::cerr << "csslam_server: gRPC did not stop within " << kGrpcStopS
              << " s of the shutdown (the sessions were saved): exiting anyway\n";
    std::fflush(nullptr);
    std::_Exit(1);
  }
  grpc_stop.join();
  LOG(INFO) << "csslam_server: stopped";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const int code = csslam::InitTool(
      "csslam_server",
      "the csslam server as its own process: one session (history, map) per device.\n"
      "  csslam_server --listen=127.0.0.1:50051 --wal_dir=DIR --export_dir=DIR\n"
      "  csslam_server --listen=0.0.0.0:50051 --tokens_file=tokens --tls_cert=server.pem "
      "--tls_key=server.key\n"
      "Stops cleanly on SIGINT or SIGTERM; drains on SIGUSR1 (--drain_s).",
      &argc, &argv);
  if (code >= 0) return code;
  // The maps are written on SIGTERM: a folder that cannot take them is found now.
  csslam::FlagChecks checks;
  checks.OutputDir("export_dir", FLAGS_export_dir);
  if (!checks.ok()) return checks.Report();
  return Run();
}
