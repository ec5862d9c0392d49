#include "net/offload_service.h"

#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <thread>

#include <glog/logging.h>

#include "net/admission.h"
#include "net/durable_file.h"
#include "net/offload_service_internal.h"
#include "net/serve_stream.h"
#include "net/session_map.h"
#include "net/step_log.h"
#include "net/step_validator.h"
#include "offload/configuration.h"

namespace csslam {
namespace {

using SteadyClock = std::chrono::steady_clock;

// A Hello is an id, a token and a few numbers: well under a kilobyte.
constexpr std::size_t kMaxHelloBytes = 16 << 10;

SteadyClock::duration Seconds(double s) {
  return std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(s));
}

// The last summary the device received (Session::Attach), if its Hello says.
std::optional<int> LastSummaryStep(const v1::Hello& hello) {
  if (!hello.has_last_summary_step()) return std::nullopt;
  return hello.last_summary_step();
}

}  // namespace

// Shared with net/offload_service_maps.cc (net/offload_service_internal.h).
namespace service_internal {

// The device's configuration as server options; "" or what is wrong with it.
std::string ServerOptionsOf(const v1::DeviceConfig& config, VariableType* type,
                            ServerOptions* options) {
  const Status status = VariableTypeFromWire(config.variable_type(), "config.variable_type", type);
  if (!status.ok()) return status.message();
  if (*type == VariableType::kPoint3) return "config.variable_type: landmarks are not poses";
  Configuration configuration;
  const Status parsed = ParseConfiguration(config.config(), &configuration);
  if (!parsed.ok()) return "config.config: " + parsed.message();
  if (!configuration.uses_server) {
    return "config.config: '" + config.config() + "' runs without a server";
  }
  ApplyConfiguration(configuration, options);
  if (config.separator_size() < 1 || config.separator_size() > 100000) {
    return "config.separator_size: " + std::to_string(config.separator_size()) +
           ", must be in [1, 100000]";
  }
  options->separator_size = config.separator_size();
  if (config.server_iterations() < 1 || config.server_iterations() > 1000) {
    return "config.server_iterations: " + std::to_string(config.server_iterations()) +
           ", must be in [1, 1000]";
  }
  options->max_iterations = config.server_iterations();
  if (!(config.server_function_tolerance() > 0.0) ||
      !std::isfinite(config.server_function_tolerance())) {
    return "config.server_function_tolerance: must be finite and > 0";
  }
  options->function_tolerance = config.server_function_tolerance();
  std::string error;
  if (!options->IsValid(&error)) return "config: " + error;
  return "";
}

std::string ConfigKey(const v1::DeviceConfig& c) {
  return c.config() + "/" + std::to_string(c.variable_type()) + "/" +
         std::to_string(c.separator_size()) + "/" + std::to_string(c.server_iterations()) +
         "/" + std::to_string(c.server_function_tolerance());
}

std::string LogPath(const std::string& dir, const std::string& device_id) {
  return (std::filesystem::path(dir) / (device_id + ".wal")).string();
}

namespace {

// Copies the whole of `log` to LOG.damaged (LOG.damaged.1, .2, ... when taken), durably;
// `copy`: its path.
Status KeepDamagedCopy(const std::string& log, std::string* copy) {
  *copy = log + ".damaged";
  for (int n = 1; std::filesystem::exists(*copy); ++n) {
    *copy = log + ".damaged." + std::to_string(n);
  }
  std::ifstream in(log, std::ios::binary);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (!in.good() && !in.eof()) return Status::Error("cannot read " + log);
  return WriteFileDurably(*copy, bytes.str());
}

}  // namespace

Status CutDamagedTail(const std::string& log, const StepLogContents& contents) {
  std::string copy;
  const Status kept = KeepDamagedCopy(log, &copy);
  if (!kept.ok()) {
    return Status::Error(contents.tail_problem + "; cannot keep a copy before cutting it (" +
                         kept.message() + ")");
  }
  LOG(WARNING) << "server: " << contents.tail_problem << ": cutting the last "
               << contents.file_bytes - contents.valid_bytes << " bytes; "
               << contents.steps.size() << " steps before it are kept; the whole "
               << "original is in " << copy;
  return TruncateStepLog(log, contents.valid_bytes);
}

grpc::Status Refuse(grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
                    grpc::StatusCode code, const std::string& reason, const std::string& peer) {
  LOG(WARNING) << "server: refused a device" << (peer.empty() ? "" : " from " + peer) << ": "
               << reason;
  v1::ServerToDevice refusal;
  refusal.mutable_refusal()->set_reason(reason);
  stream->Write(refusal);
  return grpc::Status(code, reason);
}

grpc::Status RefuseAdmission(
    grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
    const std::string& device_id, const std::string& problem, bool temporary,
    const std::string& to) {
  if (temporary) {
    LOG(WARNING) << "server: device " << device_id << " not admitted" << to
                 << " for now: " << problem;
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, device_id + ": " + problem);
  }
  return Refuse(stream, grpc::StatusCode::FAILED_PRECONDITION, device_id + ": " + problem);
}

bool WriteWelcome(grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
                  bool resumed, int next_expected_step) {
  v1::ServerToDevice welcome;
  welcome.mutable_welcome()->set_protocol_version(v1::PROTOCOL_VERSION_CURRENT);
  welcome.mutable_welcome()->set_resumed(resumed);
  welcome.mutable_welcome()->set_next_expected_step(next_expected_step);
  return stream->Write(welcome);
}

}  // namespace service_internal

using namespace service_internal;  // NOLINT: this file's own helpers

void LogSessionStats(const std::string& device_id, const SessionStats& s) {
  LOG(INFO) << "session " << device_id << ": " << s.steps_received << " steps ("
            << s.duplicate_steps << " resent duplicates ignored), " << s.cycles
            << " cycles, cycle time mean "
            << (s.cycles > 0 ? s.cycle_time_total_s / s.cycles : 0.0) << " s max "
            << s.cycle_time_max_s << " s, " << s.summaries << " summaries, " << s.packages
            << " loop-closure packages (front end "
            << (s.packages > 0 ? s.package_time_total_s / s.packages : 0.0) << " s mean, "
            << s.package_time_max_s << " s max each; "
            << s.covered_packages_skipped << " not built, a cycle had covered their step), "
            << s.outbound_dropped << " dropped; catch-up: "
            << s.caught_up_steps << " steps, " << s.suppressed_summaries << " summaries and "
            << s.suppressed_packages << " packages not sent; "
            << s.resume_discarded_summaries << " summaries built before a resume not sent; "
            << s.delivered_for_previous_server << " messages of its previous server sent for it ("
            << s.superseded_by_delivered << " own summaries not sent instead); "
            << s.resumes_continued << " resumes kept what was queued ("
            << s.summaries_resent << " summaries sent again, lost with a stream; "
            << s.resume_outdated_summaries
            << " queued through an outage not sent, their separators dropped); "
            << s.restored_steps << " steps restored"
            << (s.restore_cycle_s > 0.0
                    ? " (replayed in one cycle of " + std::to_string(s.restore_cycle_s) +
                          " s: " + std::to_string(s.restore_cycle_steps) + " steps with the resend, " +
                          std::to_string(s.restore_cycle_iterations) + " iterations, solve " +
                          std::to_string(s.restore_cycle_solve_s) + " s)"
                    : std::string())
            << ", " << s.logged_steps << " logged, " << s.log_errors
            << " log errors";
}

OffloadService::OffloadService(const OffloadServiceOptions& options)
    : options_(options), gate_(options.max_streams, options.hello_timeout_s) {
  sweeper_ = std::thread([this] {
    std::unique_lock<std::mutex> lock(mutex_);
    while (!shutting_down_) {
      stop_sweeping_.wait_for(lock, std::chrono::milliseconds(100));
      if (shutting_down_) break;
      lock.unlock();
      Sweep(SteadyClock::now());
      lock.lock();
    }
  });
}

OffloadService::~OffloadService() { Shutdown(); }

void OffloadService::Sweep(SteadyClock::time_point now) {
  const int expired = gate_.ExpireHellos(now);
  if (expired > 0) {
    LOG(WARNING) << "server: ended " << expired << " streams that sent no Hello within "
                 << options_.hello_timeout_s << " s (--hello_timeout_s)";
  }
  const StreamGate::Counts counts = gate_.counts();
  if (counts.displaced + counts.refused > gate_logged_ && now >= gate_log_due_) {
    LOG(WARNING) << "server: " << counts.open << " streams open (--max_streams "
                 << options_.max_streams << "), " << counts.waiting_for_hello
                 << " without a Hello; so far " << counts.displaced
                 << " streams without a Hello ended to make room and " << counts.refused
                 << " refused";
    gate_logged_ = counts.displaced + counts.refused;
    gate_log_due_ = now + std::chrono::seconds(5);
  }
  SweepMaps(now);
  if (options_.session_idle_s <= 0.0) return;
  std::vector<std::pair<std::string, std::shared_ptr<Session>>> idle;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (shutting_down_) return;
    for (auto it = sessions_.begin(); it != sessions_.end();) {
      if (it->second.attached == nullptr &&
          now - it->second.idle_since > Seconds(options_.session_idle_s)) {
        idle.emplace_back(it->first, it->second.session);
        it = sessions_.erase(it);
      } else {
        ++it;
      }
    }
  }
  for (const auto& [id, session] : idle) {
    LOG(INFO) << "server: session " << id << " had no stream for " << options_.session_idle_s
              << " s (--session_idle_s): closing it";
    Close(id, session.get(), CloseReason::kIdle);
  }
}

void OffloadService::Shutdown() {
  std::map<std::string, Entry> sessions;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    shutting_down_ = true;
    stop_sweeping_.notify_all();
    for (auto& [id, entry] : sessions_) {
      if (entry.attached != nullptr) entry.attached->TryCancel();
    }
    sessions.swap(sessions_);
  }
  gate_.CancelAll();
  if (sweeper_.joinable() && sweeper_.get_id() != std::this_thread::get_id()) sweeper_.join();
  // Side by side: a session's stop waits for its cycle in progress, and its device
  // (with a log store) waits for its release, not for every other session's.
  std::vector<std::pair<const std::string, Entry>*> queue;
  for (auto& item : sessions) queue.push_back(&item);
  std::atomic<std::size_t> next{0};
  std::vector<std::thread> stoppers;
  const std::size_t workers = std::min<std::size_t>(queue.size(), kParallelStops);
  for (std::size_t w = 0; w < workers; ++w) {
    stoppers.emplace_back([&] {
      for (std::size_t i = next++; i < queue.size(); i = next++) {
        HandOver(queue[i]->first, queue[i]->second.session.get());
      }
    });
  }
  for (std::thread& t : stoppers) t.join();
  StopMaps();
}

void OffloadService::Drain() {
  std::lock_guard<std::mutex> lock(mutex_);
  draining_ = true;
}

void OffloadService::HandOver(const std::string& device_id, Session* session) {
  bool draining = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    draining = draining_;
  }
  // With a log store, what the session had built for its device and not sent
  // (summaries and packages held for the device's later steps) goes with it, before
  // its ownership does: the server that restores it next sends them on their steps
  // (Session::Deliver).
  const auto keep_undelivered = [&] {
    if (options_.log_store == nullptr) return;
    const v1::HandOver undelivered = session->Undelivered();
    // Nothing queued, nothing known of what it was built after: nothing to keep.
    if (undelivered.messages_size() == 0 && !undelivered.has_previous_summary_step()) return;
    const Status kept = options_.log_store->SaveUndelivered(device_id, undelivered);
    if (!kept.ok()) LOG(WARNING) << "server: " << kept.message() << " (its next server rebuilds them)";
  };
  if (draining && options_.log_store != nullptr) {
    // The session lives on in the store, and the server that takes it over saves its
    // map: none here. Its device is reconnecting meanwhile, its next server waiting
    // for the session's lock: released once the cycle in progress has queued its
    // summary (which the next server's replay would deliver a whole solve later), not
    // after the front end's package in progress, which finishes before Stop returns.
    const auto start = SteadyClock::now();
    session->Halt();
    keep_undelivered();
    session->ReleaseLog();
    LOG(INFO) << "server: draining: released the session of " << device_id << " in "
              << std::chrono::duration<double>(SteadyClock::now() - start).count() << " s";
    session->Stop();
  } else {
    session->Stop();
    keep_undelivered();
    Export(session);
    session->ReleaseLog();
  }
  LogSessionStats(device_id, session->stats());
}

std::string OffloadService::NewSession(const v1::LogHeader& header,
                                       std::shared_ptr<Session>* session, bool* temporary) {
  *temporary = false;
  VariableType type;
  ServerOptions server_options;
  const std::string problem = ServerOptionsOf(header.config(), &type, &server_options);
  if (!problem.empty()) return problem;
  std::unique_ptr<StepLog> log;
  if (options_.log_store != nullptr) {
    bool busy = false;
    const Status created = options_.log_store->Create(header, &log, &busy);
    if (!created.ok()) {
      // Another server owning the session is passing; the database failing is not.
      LOG(WARNING) << "server: " << created.message() << " (the device is told to retry)";
      *temporary = true;
      return "the server cannot log this session now (" + created.message() + "); retry later";
    }
  } else if (!options_.wal_dir.empty()) {
    const Status created =
        StepLog::Create(LogPath(options_.wal_dir, header.device_id()), header, options_.fsync, &log);
    if (!created.ok()) {
      LOG(ERROR) << "server: " << created.message() << " (the device is told to retry)";
      *temporary = true;
      return "the server cannot log this session now (" + created.message() + "); retry later";
    }
  }
  *session = std::make_shared<Session>(header, type, server_options, options_.session,
                                       std::move(log));
  return "";
}

bool OffloadService::Export(Session* session) {
  bool durable = false;
  if (!options_.export_dir.empty()) {
    const Status saved = session->ExportMap(options_.export_dir);
    if (saved.ok()) {
      LOG(INFO) << "server: wrote the map of " << session->device_id() << " to "
                << options_.export_dir << "/" << session->device_id() << ".g2o";
    } else {
      LOG(ERROR) << "server: the map of " << session->device_id()
                 << " was not written: " << saved.message();
    }
    durable = saved.ok();
  }
  if (options_.log_store != nullptr) {
    // The same two files' contents in the store's table, where any server finds them.
    std::string g2o, map;
    Status saved = session->FormatMap(&g2o, &map);
    if (saved.ok()) saved = options_.log_store->SaveMap(session->device_id(), g2o, map);
    if (saved.ok()) {
      LOG(INFO) << "server: saved the map of " << session->device_id() << " in "
                << options_.log_store->where();
    } else {
      LOG(ERROR) << "server: the map of " << session->device_id()
                 << " was not saved: " << saved.message();
    }
    durable = durable || saved.ok();
  }
  return durable;
}

void OffloadService::Close(const std::string& device_id, Session* session,
                           CloseReason why) {
  session->Stop();
  const bool exported = Export(session);
  const std::string log = session->log_path();
  if (options_.log_store != nullptr) {
    // An idle session's stored log stays: its device may resume on another server.
    // After a goodbye it goes once the map is saved (in the store's table, or files).
    if (why == CloseReason::kGoodbye && exported) {
      const Status removed = options_.log_store->Remove(device_id);
      if (!removed.ok()) LOG(WARNING) << "server: " << removed.message();
    }
  } else if (!log.empty()) {
    // After a goodbye the device is done: without an export directory its history is
    // not wanted. An idle device may not be: its log is the only copy of its history.
    const bool done = why == CloseReason::kGoodbye;
    if (exported || (done && options_.export_dir.empty())) {
      // The map is safe (or not wanted): the log would only resurrect the session.
      std::error_code error;
      std::filesystem::remove(log, error);
      if (error) LOG(WARNING) << "server: cannot remove " << log << ": " << error.message();
    } else {
      LOG(ERROR) << "server: keeping the log " << log << " of " << device_id << " ("
                 << (done ? "goodbye" : "idle") << "): its map "
                 << (options_.export_dir.empty() ? "has no --export_dir to go to"
                                                 : "could not be exported")
                 << "; it is restored on the next start";
    }
  }
  LogSessionStats(device_id, session->stats());
}

std::string OffloadService::AddRestored(const v1::LogHeader& header,
                                        std::vector<StepMessage> steps,
                                        std::unique_ptr<StepLog> log, RecoverySummary* summary,
                                        const v1::HandOver& undelivered) {
  const std::string& id = header.device_id();
  std::string problem = CheckDeviceId(id);
  VariableType type;
  ServerOptions server_options;
  if (problem.empty()) problem = ServerOptionsOf(header.config(), &type, &server_options);
  if (!problem.empty()) return problem;
  Entry entry;
  entry.session = std::make_shared<Session>(header, type, server_options, options_.session,
                                            std::move(log));
  entry.config_key = ConfigKey(header.config());
  int restored = 0;
  const Status valid = entry.session->Restore(std::move(steps), &restored);
  if (!valid.ok()) return valid.message();
  entry.session->Deliver(undelivered);
  std::lock_guard<std::mutex> lock(mutex_);
  sessions_[id] = std::move(entry);
  ++summary->sessions;
  summary->steps += restored;
  return "";
}

Status OffloadService::RestoreLog(const std::filesystem::path& path, RecoverySummary* summary) {
  StepLogContents contents;
  Status status = ReadStepLog(path.string(), options_.limits, &contents);
  if (contents.unreadable) {
    // Not damaged, only out of reach (permissions, I/O): nothing is cut, renamed or
    // replaced.
    return status;
  }
  if (status.ok() && contents.header.device_id() != path.stem().string()) {
    status = Status::Error(path.string() + ": holds device " + contents.header.device_id());
  }
  std::unique_ptr<StepLog> log;
  // A step the session would refuse (a log from another version, or edited) ends
  // the log like a bad record.
  VariableType type;
  ServerOptions ignored;
  std::string problem =
      status.ok() ? ServerOptionsOf(contents.header.config(), &type, &ignored) : "";
  if (status.ok() && problem.empty()) {
    StepValidator validator(type, StepLimits());
    for (size_t k = 0; k < contents.steps.size(); ++k) {
      const Status valid = validator.Check(contents.steps[k]);
      if (!valid.ok()) {
        contents.tail_problem = path.string() + " at byte " +
                                std::to_string(contents.record_ends[k]) + ": " +
                                valid.message();
        contents.valid_bytes = contents.record_ends[k];
        contents.steps.resize(k);
        break;
      }
      validator.Accept(contents.steps[k]);
    }
  }
  if (!problem.empty()) status = Status::Error(problem);
  if (status.ok() && !contents.tail_problem.empty()) {
    ++summary->cut_tails;
    status = CutDamagedTail(path.string(), contents);
    if (!status.ok()) return status;
  }
  if (status.ok()) {
    status = StepLog::OpenForAppend(path.string(), contents.valid_bytes, options_.fsync, &log);
    // Readable but not writable (a read-only file or folder): the operator's to fix.
    if (!status.ok()) return status;
  }
  problem = status.ok() ? "" : status.message();
  if (problem.empty()) {
    const int steps = static_cast<int>(contents.steps.size());
    problem = AddRestored(contents.header, std::move(contents.steps), std::move(log), summary);
    if (problem.empty()) {
      LOG(INFO) << "server: restored device " << contents.header.device_id() << " ("
                << contents.header.config().config() << "): " << steps << " steps from "
                << path.string();
    }
  }
  if (!problem.empty()) {
    // Kept for a person to look at, out of the way of the next start.
    const std::string aside = path.string() + ".unreadable";
    std::error_code error;
    std::filesystem::rename(path, aside, error);
    if (error) {
      return Status::Error("cannot restore " + path.string() + ": " + problem +
                           "; and cannot set it aside as " + aside + ": " + error.message());
    }
    LOG(ERROR) << "server: cannot restore " << path.string() << ": " << problem
               << "; set aside as " << aside;
    ++summary->unreadable_logs;
  }
  return Status::Ok();
}

Status OffloadService::ImportMap(const std::string& dir, const std::string& id,
                                 RecoverySummary* summary) {
  SessionMap map;
  const Status status = LoadSessionMap(dir, id, options_.limits, &map);
  if (!status.ok()) return Status::Error("cannot import the map of " + id + ": " + status.message());
  return AddImported(std::move(map), dir, summary);
}

Status OffloadService::AddImported(SessionMap map, const std::string& from,
                                   RecoverySummary* summary) {
  const std::string id = map.header.device_id();
  Status status = Status::Ok();
  std::unique_ptr<StepLog> log;
  // Logged again, so that the imported session is as durable as any other.
  if (status.ok() && options_.log_store != nullptr) {
    bool busy = false;
    status = options_.log_store->Create(map.header, &log, &busy);
    for (size_t i = 0; status.ok() && i < map.steps.size(); ++i) {
      status = log->Append(map.steps[i]);
    }
  } else if (status.ok() && !options_.wal_dir.empty()) {
    status = StepLog::Create(LogPath(options_.wal_dir, id), map.header, options_.fsync, &log);
    for (size_t i = 0; status.ok() && i < map.steps.size(); ++i) {
      status = log->Append(map.steps[i]);
    }
  }
  if (!status.ok()) return Status::Error("cannot import the map of " + id + ": " + status.message());
  const int steps = static_cast<int>(map.steps.size());
  const std::string problem = AddRestored(map.header, std::move(map.steps), std::move(log), summary);
  if (!problem.empty()) return Status::Error("cannot import the map of " + id + ": " + problem);
  LOG(INFO) << "server: imported the map of " << id << " from " << from << ": " << steps
            << " steps";
  ++summary->imported_maps;
  return Status::Ok();
}

std::string OffloadService::PageIn(const v1::Hello& hello) {
  if (!hello.resume()) return "";  // a new device process starts afresh
  const std::string& id = hello.device_id();
  {
    std::unique_lock<std::mutex> lock(mutex_);
    paged_in_.wait(lock, [&] { return paging_in_.count(id) == 0; });
    if (shutting_down_ || draining_ || sessions_.count(id) > 0) return "";
    paging_in_.insert(id);
  }
  struct Paged {
    OffloadService* service;
    const std::string& id;
    ~Paged() {
      std::lock_guard<std::mutex> lock(service->mutex_);
      service->paging_in_.erase(id);
      service->paged_in_.notify_all();
    }
  } paged{this, id};
  RecoverySummary ignored;
  std::error_code error;
  if (options_.log_store != nullptr) {
    SessionLogStore::Stored stored;
    std::unique_ptr<StepLog> log;
    bool busy = false;
    const auto start = SteadyClock::now();
    const Status opened = options_.log_store->Open(id, options_.limits, &stored, &log, &busy);
    const double open_s = std::chrono::duration<double>(SteadyClock::now() - start).count();
    if (!opened.ok()) {
      // Not a new session instead: that would replace the stored history.
      LOG(WARNING) << "server: cannot page in " << id << " now: " << opened.message();
      return opened.message();
    }
    if (stored.found) {
      if (!stored.tail_problem.empty()) {
        LOG(WARNING) << "server: " << stored.tail_problem << ": the steps from there are "
                     << "deleted; " << stored.steps.size() << " steps before it are kept";
      }
      const int steps = static_cast<int>(stored.steps.size());
      const int undelivered = stored.undelivered.messages_size();
      const std::string problem = AddRestored(stored.header, std::move(stored.steps),
                                              std::move(log), &ignored, stored.undelivered);
      if (!problem.empty()) {
        LOG(ERROR) << "server: cannot restore " << id << " from " << options_.log_store->where()
                   << ": " << problem;
        return problem;
      }
      LOG(INFO) << "server: restored device " << id << " (" << stored.header.config().config()
                << "): " << steps << " steps from " << options_.log_store->where()
                << ", with " << undelivered << " messages its previous server had not sent ("
                << open_s << " s to own and read it, "
                << std::chrono::duration<double>(SteadyClock::now() - start).count() - open_s
                << " s to restore it)";
      return "";
    }
    log.reset();
    // No log (its device said goodbye): the map saved in the store, where any server
    // finds it, as a shared export directory's files.
    bool found = false;
    std::string g2o, text;
    const Status loaded = options_.log_store->LoadMap(id, &found, &g2o, &text);
    if (!loaded.ok()) {
      LOG(WARNING) << "server: cannot page in " << id << " now: " << loaded.message();
      return loaded.message();
    }
    if (found) {
      const std::string where = options_.log_store->where() + " (csslam_maps)";
      SessionMap map;
      Status imported = ParseSessionMap(id, g2o, where + " g2o of " + id, text,
                                        where + " map of " + id, options_.limits, &map);
      if (imported.ok()) imported = AddImported(std::move(map), where, &ignored);
      if (!imported.ok()) {
        LOG(ERROR) << "server: cannot page in " << id << ": " << imported.message();
      }
      return "";
    }
  }
  const std::string log = options_.wal_dir.empty() ? "" : LogPath(options_.wal_dir, id);
  if (!log.empty() && std::filesystem::exists(log, error)) {
    const Status restored = RestoreLog(log, &ignored);
    if (!restored.ok()) LOG(ERROR) << "server: cannot page in " << id << ": " << restored.message();
    return "";
  }
  if (!options_.export_dir.empty() &&
      std::filesystem::exists(std::filesystem::path(options_.export_dir) / (id + ".map"), error)) {
    const Status imported = ImportMap(options_.export_dir, id, &ignored);
    if (!imported.ok()) LOG(ERROR) << "server: cannot page in " << id << ": " << imported.message();
  }
  return "";
}

Status OffloadService::Recover(const std::string& import_dir, RecoverySummary* summary) {
  *summary = RecoverySummary();
  std::error_code error;
  if (!options_.wal_dir.empty()) {
    std::filesystem::create_directories(options_.wal_dir, error);
    if (error) return Status::Error("cannot create " + options_.wal_dir + ": " + error.message());
    std::vector<std::filesystem::path> logs;
    for (const auto& file : std::filesystem::directory_iterator(options_.wal_dir, error)) {
      if (file.path().extension() == ".wal") logs.push_back(file.path());
      // A log being created when the server died: no step of it was acknowledged.
      std::error_code ignored;
      if (file.path().extension() == ".new") std::filesystem::remove(file.path(), ignored);
    }
    if (error) return Status::Error("cannot list " + options_.wal_dir + ": " + error.message());
    std::sort(logs.begin(), logs.end());
    for (const std::filesystem::path& path : logs) {
      const Status status = RestoreLog(path, summary);
      if (!status.ok()) {
        return Status::Error(status.message() + "; not starting: fix it and start again (the "
                             "log was not cut, renamed or replaced)");
      }
    }
    const Status maps = RecoverMaps(summary);
    if (!maps.ok()) return maps;
  }
  if (!import_dir.empty()) {
    std::vector<std::string> ids;
    for (const auto& file : std::filesystem::directory_iterator(import_dir, error)) {
      if (file.path().extension() == ".map") ids.push_back(file.path().stem().string());
    }
    if (error) return Status::Error("cannot list " + import_dir + ": " + error.message());
    std::sort(ids.begin(), ids.end());
    for (const std::string& id : ids) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (sessions_.count(id) > 0) {
          LOG(WARNING) << "server: not importing the map of " << id
                       << ": its write-ahead log is newer";
          continue;
        }
      }
      if (options_.log_store != nullptr) {
        // A log of the device in the store is newer than any saved map (and another
        // server may be serving it): it is not replaced.
        SessionLogStore::Stored stored;
        std::unique_ptr<StepLog> held;
        bool busy = false;
        const Status opened = options_.log_store->Open(id, options_.limits, &stored, &held, &busy);
        if (!opened.ok() && !busy) return Status::Error("cannot import the map of " + id + ": " +
                                                        opened.message());
        if (busy || stored.found) {
          LOG(WARNING) << "server: not importing the map of " << id << ": its log in "
                       << options_.log_store->where() << " is newer";
          continue;
        }
      }
      const Status imported = ImportMap(import_dir, id, summary);
      if (!imported.ok()) return imported;
    }
  }
  return Status::Ok();
}

std::vector<std::pair<std::string, SessionStats>> OffloadService::Stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::pair<std::string, SessionStats>> out;
  for (const auto& [id, entry] : sessions_) out.emplace_back(id, entry.session->stats());
  return out;
}

std::string OffloadService::OpenSession(const v1::Hello& hello, grpc::ServerContext* context,
                                        std::shared_ptr<Session>* session, bool* resumed,
                                        int* generation, bool* temporary) {
  *temporary = false;
  VariableType type;
  ServerOptions server_options;
  const std::string problem = ServerOptionsOf(hello.config(), &type, &server_options);
  if (!problem.empty()) return problem;
  const std::string key = ConfigKey(hello.config());
  std::shared_ptr<Session> discarded;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // Passing: the device retries (through a balancer, on another server).
    if (shutting_down_ || draining_) {
      auto it = sessions_.find(hello.device_id());
      const bool held = it != sessions_.end() && hello.resume();
      if (shutting_down_ || !held) {
        *temporary = true;
        return shutting_down_ ? "the server is shutting down" : "the server is draining";
      }
    }
    auto it = sessions_.find(hello.device_id());
    if (it != sessions_.end()) {
      if (hello.resume() && it->second.config_key != key) {
        return "device " + hello.device_id() + " has a session with configuration " +
               it->second.config_key + ", the Hello asks " + key;
      }
      // A reconnect may arrive before the old stream is known dead: it takes over.
      if (it->second.attached != nullptr) it->second.attached->TryCancel();
      if (hello.resume()) {
        *resumed = true;
        it->second.attached = context;
        it->second.generation = *generation =
            it->second.session->Attach(hello.next_step(), LastSummaryStep(hello));
        *session = it->second.session;
        return "";
      }
      discarded = it->second.session;  // a new device process: start afresh
      sessions_.erase(it);
    }
    if (static_cast<int>(sessions_.size()) >= options_.max_sessions) {
      return "this server holds its maximum of " + std::to_string(options_.max_sessions) +
             " sessions";
    }
    const std::string orphan =
        options_.wal_dir.empty() ? "" : LogPath(options_.wal_dir, hello.device_id());
    std::error_code error;
    if (!discarded && !orphan.empty() && std::filesystem::exists(orphan, error)) {
      // The log of a closed session whose map could not be exported: a new session
      // must not overwrite it.
      std::string aside = orphan + ".closed";
      for (int n = 1; std::filesystem::exists(aside, error); ++n) {
        aside = orphan + ".closed." + std::to_string(n);
      }
      std::filesystem::rename(orphan, aside, error);
      if (error) {
        *temporary = true;
        return "the server cannot set aside the kept log " + orphan + " (" + error.message() +
               "); retry later";
      }
      LOG(WARNING) << "server: " << orphan << " (a closed session whose map was not exported) "
                   << "kept as " << aside << " for the new session of " << hello.device_id();
    }
    Entry entry;
    v1::LogHeader header;
    header.set_device_id(hello.device_id());
    *header.mutable_config() = hello.config();
    const std::string failed = NewSession(header, &entry.session, temporary);
    if (!failed.empty()) return failed;
    entry.config_key = key;
    entry.attached = context;
    entry.generation = *generation = entry.session->Attach(hello.next_step(), LastSummaryStep(hello));
    *session = entry.session;
    *resumed = false;
    sessions_[hello.device_id()] = std::move(entry);
  }
  if (discarded) discarded->Stop();
  return "";
}

void OffloadService::Detach(const std::string& device_id, int generation, bool close) {
  std::shared_ptr<Session> closed;
  std::shared_ptr<Session> handed;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(device_id);
    if (it == sessions_.end() || it->second.generation != generation) return;
    it->second.attached = nullptr;
    it->second.idle_since = SteadyClock::now();
    if (close) {
      closed = it->second.session;
      sessions_.erase(it);
    } else if (draining_ && options_.log_store != nullptr) {
      handed = it->second.session;
      sessions_.erase(it);
    }
  }
  if (closed) Close(device_id, closed.get(), CloseReason::kGoodbye);
  if (handed) {
    LOG(INFO) << "server: draining: handing the session of " << device_id
              << " over (its stream ended)";
    HandOver(device_id, handed.get());
  }
}

grpc::Status OffloadService::Connect(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream) {
  std::string full;
  if (!gate_.Enter(context, &full)) return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, full);
  struct Leave {
    StreamGate* gate;
    grpc::ServerContext* context;
    ~Leave() { gate->Leave(context); }
  } leave{&gate_, context};
  v1::DeviceToServer first;
  if (!stream->Read(&first)) return grpc::Status(grpc::StatusCode::CANCELLED, "no Hello");
  if (!first.has_hello()) {
    return Refuse(stream, grpc::StatusCode::INVALID_ARGUMENT,
                  "the first message of a stream must be a Hello");
  }
  if (first.ByteSizeLong() > kMaxHelloBytes) {
    const std::size_t bytes = first.ByteSizeLong();
    first.Clear();
    ::malloc_trim(0);  // a stranger's big message must not stay in the server's heap
    return Refuse(stream, grpc::StatusCode::INVALID_ARGUMENT,
                  "a Hello of " + std::to_string(bytes) + " bytes, at most " +
                      std::to_string(kMaxHelloBytes));
  }
  const v1::Hello& hello = first.hello();
  if (hello.protocol_version() != v1::PROTOCOL_VERSION_CURRENT) {
    return Refuse(stream, grpc::StatusCode::FAILED_PRECONDITION,
                  "protocol version " + std::to_string(hello.protocol_version()) +
                      " is not supported: this server speaks version " +
                      std::to_string(v1::PROTOCOL_VERSION_CURRENT));
  }
  std::string problem = CheckDeviceId(hello.device_id());
  if (problem.empty() && (hello.next_step() < 0 || hello.oldest_step_held() < 0 ||
                          hello.oldest_step_held() > hello.next_step())) {
    problem = "hello: next_step " + std::to_string(hello.next_step()) +
              " and oldest_step_held " + std::to_string(hello.oldest_step_held()) +
              " must satisfy 0 <= oldest_step_held <= next_step";
  }
  if (problem.empty() && hello.has_last_summary_step() &&
      (hello.last_summary_step() < 0 || hello.last_summary_step() >= hello.next_step())) {
    problem = "hello: last_summary_step " + std::to_string(hello.last_summary_step()) +
              " must satisfy 0 <= last_summary_step < next_step " +
              std::to_string(hello.next_step());
  }
  if (!problem.empty()) return Refuse(stream, grpc::StatusCode::INVALID_ARGUMENT, problem);
  // Admission: the same answer for an unknown device and a wrong token (an attacker
  // learns neither which ids exist nor how close a guess was).
  if (options_.tokens != nullptr && !options_.tokens->Check(hello.device_id(), hello.token())) {
    return Refuse(stream, grpc::StatusCode::UNAUTHENTICATED,
                  "device " + hello.device_id() + ": unknown device or wrong token",
                  context->peer());
  }
  gate_.Admit(context);
  const std::string id = hello.device_id();
  // A member of a shared map joins it: no session of its own (net/offload_service_maps.cc).
  const MapDefinition* member_of = options_.maps ? options_.maps->MapOf(id) : nullptr;
  if (!hello.map().empty() || member_of != nullptr) {
    return ConnectMapMember(context, stream, hello, member_of);
  }
  if (const std::string later = PageIn(hello); !later.empty()) {
    // No Refusal message (a device takes that as final): a status it retries after.
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, id + ": " + later + "; retry later");
  }
  std::shared_ptr<Session> session;
  bool resumed = false;
  int generation = 0;
  bool temporary = false;
  problem = OpenSession(hello, context, &session, &resumed, &generation, &temporary);
  if (!problem.empty()) return RefuseAdmission(stream, id, problem, temporary);
  LOG(INFO) << "server: device " << id << " " << (resumed ? "resumed" : "opened")
            << " (" << hello.config().config() << "), next step "
            << session->next_expected_step() << ", from " << context->peer();
  if (!WriteWelcome(stream, resumed, session->next_expected_step())) {
    Detach(id, generation, false);
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "could not write the Welcome");
  }

  const StreamEnd end = ServeStream(context, stream, session.get(), generation, id,
                                    options_.keepalive_s, options_.stream_timeout_s,
                                    options_.limits);
  if (!end.error.empty()) {
    Detach(id, generation, false);
    return Refuse(stream, grpc::StatusCode::INVALID_ARGUMENT, id + ": " + end.error);
  }
  const bool bye = end.bye;
  if (bye) LOG(INFO) << "server: device " << id << " said goodbye";
  Detach(id, generation, bye);
  return grpc::Status::OK;
}

}  // namespace csslam
