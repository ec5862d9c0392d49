// OffloadService's shared maps (net/offload_service.h, docs/shared_maps.md "On the
// network"): the devices a --maps_file lists join their map's MapSession.

#include <algorithm>
#include <filesystem>
#include <optional>

#include <glog/logging.h>

#include "net/admission.h"
#include "net/offload_service.h"
#include "net/offload_service_internal.h"
#include "net/serve_stream.h"
#include "net/step_log.h"

namespace csslam {
namespace {

using SteadyClock = std::chrono::steady_clock;
using namespace service_internal;  // NOLINT: the service's own helpers

const char* PoseTypeName(VariableType type) {
  return type == VariableType::kPose2 ? "SE(2)" : "SE(3)";
}

std::filesystem::path MapLogFolder(const std::string& wal_dir, const std::string& map) {
  return std::filesystem::path(wal_dir) / "maps" / map;
}

// One member's stream as ServeStream's target.
struct MemberTarget {
  MapSession* map;
  int member;
  Status Accept(StepMessage step) { return map->Accept(member, std::move(step)); }
  bool PopOutbound(int generation, SteadyClock::time_point deadline, v1::ServerToDevice* out) {
    return map->PopOutbound(member, generation, deadline, out);
  }
  bool stopped() const { return map->stopped(); }
};

void LogMapStats(const std::string& name, const MapSessionStats& s) {
  LOG(INFO) << "map " << name << ": " << s.steps_received << " steps (" << s.duplicate_steps
            << " resent duplicates ignored), " << s.cycles << " cycles, cycle time mean "
            << (s.cycles > 0 ? s.cycle_time_total_s / s.cycles : 0.0) << " s max "
            << s.cycle_time_max_s << " s, " << s.summaries << " summaries, " << s.packages
            << " loop-closure packages, " << s.ties << " ties, " << s.inter_device_edges
            << " inter-device edges entered, " << s.outbound_dropped << " dropped; "
            << s.suppressed_summaries << " summaries and " << s.suppressed_packages
            << " packages of a replay not sent; " << s.restored_steps << " steps restored, "
            << s.logged_steps << " logged, " << s.log_errors << " log errors";
}

}  // namespace

grpc::Status OffloadService::ConnectMapMember(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
    const v1::Hello& hello, const MapDefinition* member_of) {
  const std::string& id = hello.device_id();
  if (hello.map().empty()) {
    return Refuse(stream, grpc::StatusCode::FAILED_PRECONDITION,
                  id + ": device " + id + " is a member of map " + member_of->name +
                      ": its Hello must name it (csslam_device --map=" + member_of->name + ")");
  }
  if (const std::string bad = CheckMapName(hello.map()); !bad.empty()) {
    return Refuse(stream, grpc::StatusCode::INVALID_ARGUMENT, id + ": hello." + bad);
  }
  // One answer for a map that does not exist and one the device is not in: a device
  // learns nothing of other maps.
  if (member_of == nullptr || member_of->name != hello.map()) {
    return Refuse(stream, grpc::StatusCode::FAILED_PRECONDITION,
                  id + ": device " + id + " is not a member of map " + hello.map(),
                  context->peer());
  }
  std::shared_ptr<MapSession> session;
  int member = -1;
  bool resumed = false;
  int generation = 0;
  bool temporary = false;
  const std::string problem = OpenMapMember(hello, *member_of, context, &session, &member,
                                            &resumed, &generation, &temporary);
  if (!problem.empty()) {
    return RefuseAdmission(stream, id, problem, temporary, " to map " + member_of->name);
  }
  LOG(INFO) << "server: device " << id << " " << (resumed ? "resumed" : "joined") << " map "
            << member_of->name << " as its device " << member << " ("
            << hello.config().config() << "), next step " << session->next_expected_step(member)
            << ", from " << context->peer();
  if (!WriteWelcome(stream, resumed, session->next_expected_step(member))) {
    DetachMapMember(member_of->name, member, generation, false);
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "could not write the Welcome");
  }
  MemberTarget target{session.get(), member};
  const StreamEnd end = ServeStream(context, stream, &target, generation, id,
                                    options_.keepalive_s, options_.stream_timeout_s,
                                    options_.limits);
  DetachMapMember(member_of->name, member, generation, end.error.empty() && end.bye);
  if (!end.error.empty()) {
    return Refuse(stream, grpc::StatusCode::INVALID_ARGUMENT, id + ": " + end.error);
  }
  if (end.bye) {
    LOG(INFO) << "server: device " << id << " said goodbye to map " << member_of->name
              << " (its trajectory stays in the map)";
  }
  return grpc::Status::OK;
}

std::string OffloadService::OpenMapMember(const v1::Hello& hello, const MapDefinition& map,
                                          grpc::ServerContext* context,
                                          std::shared_ptr<MapSession>* session, int* member,
                                          bool* resumed, int* generation, bool* temporary) {
  *temporary = false;
  const std::string& id = hello.device_id();
  VariableType type;
  ServerOptions server_options;
  const std::string problem = ServerOptionsOf(hello.config(), &type, &server_options);
  if (!problem.empty()) return problem;
  if (map.type.has_value() && *map.type != type) {
    return "map " + map.name + "'s inter-device edges are between " + PoseTypeName(*map.type) +
           " poses, the device's poses are " + PoseTypeName(type);
  }
  const std::string key = ConfigKey(hello.config());
  *member = map.IndexOf(id);
  CHECK_GE(*member, 0);
  std::lock_guard<std::mutex> lock(mutex_);
  if (shutting_down_ || draining_) {
    *temporary = true;
    return shutting_down_ ? "the server is shutting down" : "the server is draining";
  }
  auto it = maps_.find(map.name);
  if (it == maps_.end()) {
    MapEntry entry;
    entry.session =
        std::make_shared<MapSession>(map, hello.config(), type, server_options, options_.session);
    entry.config_key = key;
    entry.members.resize(map.devices.size());
    it = maps_.emplace(map.name, std::move(entry)).first;
    LOG(INFO) << "server: map " << map.name << " (" << map.devices.size() << " devices, "
              << map.edges.size() << " inter-device edges, " << hello.config().config()
              << ") opened by its device " << id;
  }
  MapEntry& entry = it->second;
  if (entry.config_key != key) {
    return "map " + map.name + " runs configuration " + entry.config_key + ", the Hello asks " +
           key + " (the devices of a map run one configuration)";
  }
  MapMember& state = entry.members[*member];
  if (state.left == MapLeft::kGoodbye) {
    return "device " + id + " left map " + map.name + " (it said goodbye; its trajectory " +
           "stays in the map): a device joins a map once, a new run needs a new device id " +
           "or a new map";
  }
  const int has = entry.session->next_expected_step(*member);
  if (!hello.resume() && has > 0) {
    return "device " + id + " has " + std::to_string(has) + " steps in map " + map.name +
           " already: a device rejoins its map only by resuming (the same run); a new run "
           "needs a new device id or a new map";
  }
  if (!options_.wal_dir.empty() && !entry.session->HasLog(*member)) {
    const std::filesystem::path folder = MapLogFolder(options_.wal_dir, map.name);
    std::error_code error;
    std::filesystem::create_directories(folder, error);
    std::unique_ptr<StepLog> log;
    const Status created =
        error ? Status::Error("cannot create " + folder.string() + ": " + error.message())
              : StepLog::Create((folder / (id + ".wal")).string(), entry.session->Header(*member),
                                options_.fsync, &log);
    if (!created.ok()) {
      LOG(ERROR) << "server: " << created.message() << " (the device is told to retry)";
      *temporary = true;
      return "the server cannot log this device's steps now (" + created.message() +
             "); retry later";
    }
    entry.session->SetLog(*member, std::move(log));
  }
  // A reconnect may arrive before the old stream is known dead: it takes over.
  if (state.attached != nullptr) state.attached->TryCancel();
  state.attached = context;
  state.joined = true;
  state.left = MapLeft::kNo;
  entry.exported_since_left = false;
  *resumed = hello.resume() && has > 0;
  state.generation = *generation = entry.session->Attach(*member, hello.next_step());
  *session = entry.session;
  return "";
}

void OffloadService::DetachMapMember(const std::string& map, int member, int generation,
                                     bool bye) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = maps_.find(map);
  if (it == maps_.end()) return;
  MapMember& state = it->second.members.at(member);
  if (state.generation != generation) return;  // a newer stream took over
  state.attached = nullptr;
  state.idle_since = SteadyClock::now();
  if (bye) state.left = MapLeft::kGoodbye;
}

void OffloadService::SweepMaps(SteadyClock::time_point now) {
  std::vector<std::pair<std::string, std::shared_ptr<MapSession>>> done;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (shutting_down_) return;
    for (auto& [name, entry] : maps_) {
      int joined = 0, left = 0;
      for (size_t m = 0; m < entry.members.size(); ++m) {
        MapMember& state = entry.members[m];
        if (state.joined && state.left == MapLeft::kNo && state.attached == nullptr &&
            options_.session_idle_s > 0.0 &&
            now - state.idle_since >
                std::chrono::duration_cast<SteadyClock::duration>(
                    std::chrono::duration<double>(options_.session_idle_s))) {
          state.left = MapLeft::kIdle;
          LOG(INFO) << "server: device " << entry.session->member_id(static_cast<int>(m))
                    << " of map " << name << " had no stream for " << options_.session_idle_s
                    << " s (--session_idle_s): it has left the map (its trajectory stays)";
        }
        joined += state.joined ? 1 : 0;
        left += state.joined && state.left != MapLeft::kNo ? 1 : 0;
      }
      if (joined > 0 && left == joined && !entry.exported_since_left) {
        entry.exported_since_left = true;
        done.emplace_back(name, entry.session);
      }
    }
  }
  for (const auto& [name, session] : done) {
    LOG(INFO) << "server: every device of map " << name << " has left";
    LogMapStats(name, session->stats());
    ExportSharedMap(session.get(), 2.0);
  }
}

void OffloadService::ExportSharedMap(MapSession* session, double wait_s) {
  if (options_.export_dir.empty()) return;
  const Status saved = session->ExportMap(options_.export_dir, wait_s);
  if (saved.ok()) {
    LOG(INFO) << "server: wrote the joint map of " << session->name() << " to "
              << options_.export_dir << "/maps/" << session->name() << "/joint.g2o";
  } else {
    LOG(ERROR) << "server: the joint map of " << session->name()
               << " was not written: " << saved.message();
  }
}

void OffloadService::StopMaps() {
  std::map<std::string, MapEntry> maps;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto& [name, entry] : maps_) {
      for (MapMember& state : entry.members) {
        if (state.attached != nullptr) state.attached->TryCancel();
      }
    }
    maps.swap(maps_);
  }
  for (auto& [name, entry] : maps) {
    entry.session->Stop();
    ExportSharedMap(entry.session.get(), 0.0);
    entry.session->ReleaseLogs();
    LogMapStats(name, entry.session->stats());
  }
}

std::vector<std::pair<std::string, MapSessionStats>> OffloadService::MapStats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::pair<std::string, MapSessionStats>> out;
  for (const auto& [name, entry] : maps_) out.emplace_back(name, entry.session->stats());
  return out;
}

Status OffloadService::RecoverMaps(RecoverySummary* summary) {
  const std::filesystem::path root = std::filesystem::path(options_.wal_dir) / "maps";
  std::error_code error;
  if (!std::filesystem::is_directory(root, error)) return Status::Ok();
  std::vector<std::filesystem::path> folders;
  for (const auto& entry : std::filesystem::directory_iterator(root, error)) {
    if (entry.is_directory()) folders.push_back(entry.path());
  }
  if (error) return Status::Error("cannot list " + root.string() + ": " + error.message());
  std::sort(folders.begin(), folders.end());
  for (const std::filesystem::path& folder : folders) {
    const std::string name = folder.filename().string();
    const MapDefinition* map = options_.maps ? options_.maps->Find(name) : nullptr;
    if (map == nullptr) {
      LOG(ERROR) << "server: " << folder.string() << " holds the logs of map " << name
                 << ", which --maps_file does not define: not restored (left as it is)";
      continue;
    }
    const Status restored = RestoreMap(*map, folder, summary);
    if (!restored.ok()) {
      return Status::Error(restored.message() + "; not starting: fix it and start again");
    }
  }
  return Status::Ok();
}

Status OffloadService::RestoreMap(const MapDefinition& map, const std::filesystem::path& folder,
                                  RecoverySummary* summary) {
  const int k = static_cast<int>(map.devices.size());
  std::vector<std::vector<StepMessage>> steps(k);
  std::vector<std::unique_ptr<StepLog>> logs(k);
  std::optional<v1::DeviceConfig> config;
  std::string config_from;
  std::error_code error;
  std::vector<std::filesystem::path> paths;
  for (const auto& file : std::filesystem::directory_iterator(folder, error)) {
    if (file.path().extension() == ".wal") paths.push_back(file.path());
  }
  if (error) return Status::Error("cannot list " + folder.string() + ": " + error.message());
  std::sort(paths.begin(), paths.end());
  for (const std::filesystem::path& path : paths) {
    const std::string id = path.stem().string();
    const int member = map.IndexOf(id);
    StepLogContents contents;
    Status status = ReadStepLog(path.string(), options_.limits, &contents);
    if (contents.unreadable) return status;  // out of reach: the operator's to fix
    std::string problem = status.ok() ? "" : status.message();
    if (problem.empty() && member < 0) {
      problem = "device " + id + " is not a member of map " + map.name + " (--maps_file)";
    }
    if (problem.empty() &&
        (contents.header.device_id() != id || contents.header.map() != map.name)) {
      problem = "holds device " + contents.header.device_id() + " of map '" +
                contents.header.map() + "'";
    }
    if (!problem.empty()) {
      const std::string aside = path.string() + ".unreadable";
      std::filesystem::rename(path, aside, error);
      if (error) {
        return Status::Error("cannot restore " + path.string() + ": " + problem +
                             "; and cannot set it aside as " + aside + ": " + error.message());
      }
      LOG(ERROR) << "server: cannot restore " << path.string() << ": " << problem
                 << "; set aside as " << aside;
      ++summary->unreadable_logs;
      continue;
    }
    if (!config.has_value()) {
      config = contents.header.config();
      config_from = path.string();
    } else if (ConfigKey(*config) != ConfigKey(contents.header.config())) {
      return Status::Error(path.string() + ": configuration " +
                           ConfigKey(contents.header.config()) + ", but " + config_from +
                           " has " + ConfigKey(*config) +
                           " (the devices of a map run one configuration)");
    }
    if (!contents.tail_problem.empty()) {
      ++summary->cut_tails;
      status = CutDamagedTail(path.string(), contents);
      if (!status.ok()) return status;
    }
    status = StepLog::OpenForAppend(path.string(), contents.valid_bytes, options_.fsync,
                                    &logs[member]);
    if (!status.ok()) return status;
    steps[member] = std::move(contents.steps);
  }
  if (!config.has_value()) return Status::Ok();  // no member's log
  VariableType type;
  ServerOptions server_options;
  const std::string problem = ServerOptionsOf(*config, &type, &server_options);
  if (!problem.empty()) return Status::Error(config_from + ": " + problem);
  if (map.type.has_value() && *map.type != type) {
    return Status::Error(config_from + ": the devices' poses are " + PoseTypeName(type) +
                         ", map " + map.name + "'s inter-device edges " +
                         PoseTypeName(*map.type));
  }
  MapEntry entry;
  entry.session = std::make_shared<MapSession>(map, *config, type, server_options, options_.session);
  entry.config_key = ConfigKey(*config);
  entry.members.resize(k);
  for (int m = 0; m < k; ++m) {
    entry.members[m].joined = logs[m] != nullptr;
    if (logs[m] != nullptr) entry.session->SetLog(m, std::move(logs[m]));
  }
  std::vector<int> restored;
  const Status valid = entry.session->Restore(std::move(steps), &restored);
  // A step the map refuses (a log edited, or of another version) is not appended to.
  if (!valid.ok()) return Status::Error("cannot restore map " + map.name + ": " + valid.message());
  int total = 0;
  for (const int n : restored) total += n;
  LOG(INFO) << "server: restored map " << map.name << " (" << config->config() << "): "
            << total << " steps from the logs in " << folder.string();
  std::lock_guard<std::mutex> lock(mutex_);
  maps_[map.name] = std::move(entry);
  ++summary->shared_maps;
  summary->shared_map_steps += total;
  return Status::Ok();
}

}  // namespace csslam
