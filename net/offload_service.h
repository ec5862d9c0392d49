#ifndef CSSLAM_NET_OFFLOAD_SERVICE_H_
#define CSSLAM_NET_OFFLOAD_SERVICE_H_

#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "net/admission.h"
#include "net/codec.h"
#include "net/map_session.h"
#include "net/map_table.h"
#include "net/proto/csslam.grpc.pb.h"
#include "net/session.h"
#include "net/session_log_store.h"
#include "net/session_map.h"
#include "net/stream_gate.h"

namespace csslam {

struct OffloadServiceOptions {
  SessionOptions session;
  double keepalive_s = 0.5;       ///< a Ping down when nothing was sent this long
  double stream_timeout_s = 5.0;  ///< nothing heard from the device this long: end it
  int max_sessions = 64;
  // Streams at once (each holds a server thread); when full, a new stream displaces
  // the oldest one that has not said Hello (net/stream_gate.h).
  int max_streams = 256;
  double hello_timeout_s = 5.0;  ///< a stream without an accepted Hello this long: ended
  // A session with no stream this long is closed as on a goodbye: exported, its log
  // removed once the export is durable (without an export directory: kept) (0: never).
  double session_idle_s = 3600.0;
  CodecLimits limits;
  // Durability (net/step_log.h): each session's write-ahead log is WAL_DIR/DEVICE_ID.wal
  // ("" : none, acknowledgements are volatile).
  std::string wal_dir;
  FsyncPolicy fsync = FsyncPolicy::kAlways;
  // Or the logs in a store shared by a fleet (net/session_log_store.h; wal_dir then
  // ""): nothing is restored at start; a resuming device's session is read from the
  // store when its Hello arrives, on whichever server it reaches, once no other server
  // owns it (until then the device is told to retry). An idle session's stored log
  // is kept when it closes, so that another server can take it over.
  std::shared_ptr<SessionLogStore> log_store;
  // A session's map (net/session_map.h) is written here when the device says goodbye
  // and, for every session, at Shutdown ("" : never).
  std::string export_dir;
  // Admission (net/admission.h): null admits any device (csslam_server then listens on
  // loopback only); otherwise a Hello must carry its device's token.
  std::shared_ptr<const TokenTable> tokens;
  // Shared maps (csslam_server --maps_file; docs/shared_maps.md): a member device joins
  // its map (Hello.map) instead of opening a session of its own. Null: no maps. Their
  // logs are files only (WAL_DIR/maps/NAME/DEVICE_ID.wal; not with a log store).
  std::shared_ptr<const MapTable> maps;
};

struct RecoverySummary {
  int sessions = 0;          ///< restored
  int steps = 0;             ///< restored, over all sessions
  int cut_tails = 0;         ///< logs cut at a torn or corrupt record (copy: LOG.damaged)
  int unreadable_logs = 0;   ///< unusable (no header, bad configuration): LOG.unreadable
  int imported_maps = 0;
  int shared_maps = 0;        ///< shared maps restored from their members' logs
  int shared_map_steps = 0;   ///< ... their steps, over all members
};

// The server's end of the link: one Session per device id, created on its Hello with
// the device's configuration, resumed when the device reconnects, freed on its Bye or
// when idle (and paged in again, from its log or exported map, if the device resumes).
// Sessions share nothing. A device listed in a shared map (OffloadServiceOptions::maps)
// joins that map instead (one MapSession per map, created when its first member says
// Hello or restored from its members' logs at start): maps share nothing with each
// other nor with sessions, and a member only ever feeds and hears its own map.
class OffloadService final : public v1::Offload::Service {
 public:
  explicit OffloadService(const OffloadServiceOptions& options);
  ~OffloadService() override;

  grpc::Status Connect(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream) override;

  // Before serving: restores every session of the write-ahead log directory, then,
  // from `import_dir` ("" : none), the saved maps of devices that have no log. Logged
  // as it goes. A log that cannot be opened, read, cut or appended to (permissions, a
  // read-only folder, I/O) is an error naming the file and errno, and nothing is
  // changed: the operator fixes it and starts again. A readable log with a bad record
  // is cut before it, after a durable copy of the whole original (LOG.damaged); one
  // with no usable header or configuration is set aside as LOG.unreadable.
  Status Recover(const std::string& import_dir, RecoverySummary* summary);
  // Refuses new devices, ends every stream and stops every session (each finishes
  // the cycle it is in), writing each one's map to the export directory; sessions are
  // stopped side by side (at most kParallelStops at once), and each one's log (with a
  // log store: its ownership) is released as soon as its own map is saved, so that
  // another server can take it over without waiting for the rest. Then shut the
  // grpc::Server down.
  void Shutdown();
  // A drain (csslam_server on SIGUSR1, while a load balancer takes it out of its
  // rotation): streams already here are still served, a new stream is told to retry
  // (UNAVAILABLE, which a device retries elsewhere), and with a log store a session
  // whose stream ends is handed over at once (stopped, its ownership released; its
  // map is not saved here: its history is in the store, and the server that takes it
  // over saves it) so that its device, reconnecting through the balancer, is restored
  // by another server without waiting for this one to stop. Shutdown follows (the
  // sessions left are handed over the same way).
  void Drain();
  static constexpr int kParallelStops = 16;
  // One round of housekeeping at `now` (a thread of the service runs it every 0.1 s):
  // streams past their Hello deadline are ended, idle sessions closed.
  void Sweep(std::chrono::steady_clock::time_point now);
  std::vector<std::pair<std::string, SessionStats>> Stats() const;
  std::vector<std::pair<std::string, MapSessionStats>> MapStats() const;

 private:
  struct Entry {
    std::shared_ptr<Session> session;
    std::string config_key;
    grpc::ServerContext* attached = nullptr;  // the stream using it, if any
    int generation = 0;
    std::chrono::steady_clock::time_point idle_since = std::chrono::steady_clock::now();
  };
  // Finds or creates the session of a validated Hello; "" or why it is refused.
  // `temporary`: the refusal is the server's own passing trouble (its log cannot be
  // created: disk full, I/O), which the device retries, not a refusal of the device.
  std::string OpenSession(const v1::Hello& hello, grpc::ServerContext* context,
                          std::shared_ptr<Session>* session, bool* resumed,
                          int* generation, bool* temporary);
  void Detach(const std::string& device_id, int generation, bool close);
  // Restores one log as a session (cut after a copy when damaged, set aside as
  // LOG.unreadable when unusable); an error when the log cannot be read, cut or
  // appended to (then it is left as it is).
  Status RestoreLog(const std::filesystem::path& path, RecoverySummary* summary);
  // Loads DIR/ID.{g2o,map} as a session (logged again when there is a log directory).
  Status ImportMap(const std::string& dir, const std::string& id, RecoverySummary* summary);
  // A loaded map as a session, logged again (in the log store or directory); `from`
  // names where it came from in messages.
  Status AddImported(SessionMap map, const std::string& from, RecoverySummary* summary);
  // A session from restored steps (and what its previous server had not sent: Deliver);
  // "" or why not.
  std::string AddRestored(const v1::LogHeader& header, std::vector<StepMessage> steps,
                          std::unique_ptr<StepLog> log, RecoverySummary* summary,
                          const v1::HandOver& undelivered = v1::HandOver());
  // A resuming device whose session was closed (idle) gets it back: from its kept log,
  // else from its exported map. "" or, with a log store, why it cannot now (another
  // server owns the session, the store is unreachable): the device is to retry.
  std::string PageIn(const v1::Hello& hello);
  // A new session (with a new log when there is a log directory); "" or why not
  // (`temporary`: the log could not be created).
  std::string NewSession(const v1::LogHeader& header, std::shared_ptr<Session>* session,
                         bool* temporary);
  // Writes a stopped session's map to the export directory (if any); true when it is
  // durably there (a log may then go).
  bool Export(Session* session);
  enum class CloseReason { kGoodbye, kIdle };
  // A closed session: its map exported, its log removed only when the export is
  // durable (after a goodbye without an export directory: removed, the device is
  // done; an idle session's log is then kept).
  void Close(const std::string& device_id, Session* session, CloseReason why);
  // A session leaving this server alive (a drain, a shutdown): stopped, its map
  // exported (not in a drain with a log store: the next server has the session and
  // saves its map), with a log store what it had not sent to its device kept with
  // its log (SaveUndelivered), its log released, its figures logged.
  void HandOver(const std::string& device_id, Session* session);

  // Shared maps (net/offload_service_maps.cc). A map lives for the server's life (and
  // across restarts, by its members' logs): a member that leaves (goodbye, idle)
  // keeps its trajectory in it; once every member that joined has left, the joint map
  // is exported (export_dir), and again at Shutdown.
  enum class MapLeft { kNo, kGoodbye, kIdle };
  struct MapMember {
    grpc::ServerContext* attached = nullptr;
    int generation = 0;
    bool joined = false;  // has said Hello (or has a restored log)
    MapLeft left = MapLeft::kNo;
    std::chrono::steady_clock::time_point idle_since = std::chrono::steady_clock::now();
  };
  struct MapEntry {
    std::shared_ptr<MapSession> session;
    std::string config_key;
    std::vector<MapMember> members;
    bool exported_since_left = false;  // the all-left export is done
  };
  // The stream of a member of `map` after its admission (tokens checked): its Hello
  // checked against the map (name, membership, configuration, type), then served.
  grpc::Status ConnectMapMember(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
      const v1::Hello& hello, const MapDefinition* member_of);
  // Finds or creates the map of a checked Hello and attaches the member; "" or why not
  // (`temporary`: the server's passing trouble, which the device retries).
  std::string OpenMapMember(const v1::Hello& hello, const MapDefinition& map,
                            grpc::ServerContext* context, std::shared_ptr<MapSession>* session,
                            int* member, bool* resumed, int* generation, bool* temporary);
  void DetachMapMember(const std::string& map, int member, int generation, bool bye);
  // Restores every map with logs under WAL_DIR/maps (a folder of a map the table does
  // not define is left alone, with an error logged).
  Status RecoverMaps(RecoverySummary* summary);
  Status RestoreMap(const MapDefinition& map, const std::filesystem::path& folder,
                    RecoverySummary* summary);
  // Marks idle members left; exports a map all of whose joined members have left.
  void SweepMaps(std::chrono::steady_clock::time_point now);
  void ExportSharedMap(MapSession* session, double wait_s);
  void StopMaps();  // at Shutdown: every map stopped, exported, its logs released
  std::map<std::string, MapEntry> maps_;  // with mutex_

  const OffloadServiceOptions options_;
  StreamGate gate_;
  // Sweep's report of the gate's displacements and refusals (at most one per 5 s).
  long long gate_logged_ = 0;
  std::chrono::steady_clock::time_point gate_log_due_;
  mutable std::mutex mutex_;
  std::map<std::string, Entry> sessions_;
  // Devices being paged in: one PageIn per device at a time, different devices side
  // by side (a log store may wait for a session's owner to let it go). With mutex_.
  std::set<std::string> paging_in_;
  std::condition_variable paged_in_;
  bool shutting_down_ = false;
  bool draining_ = false;
  std::condition_variable stop_sweeping_;  // with mutex_
  std::thread sweeper_;
};

// Logs one session's figures (at close and at shutdown).
void LogSessionStats(const std::string& device_id, const SessionStats& stats);

}  // namespace csslam

#endif  // CSSLAM_NET_OFFLOAD_SERVICE_H_
