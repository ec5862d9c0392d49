#ifndef CSSLAM_NET_OFFLOAD_SERVICE_H_
#define CSSLAM_NET_OFFLOAD_SERVICE_H_

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "net/admission.h"
#include "net/codec.h"
#include "net/proto/csslam.grpc.pb.h"
#include "net/session.h"

namespace csslam {

struct OffloadServiceOptions {
  SessionOptions session;
  double keepalive_s = 0.5;       ///< a Ping down when nothing was sent this long
  double stream_timeout_s = 5.0;  ///< nothing heard from the device this long: end it
  int max_sessions = 64;
  CodecLimits limits;
  // Durability (net/step_log.h): each session's write-ahead log is WAL_DIR/DEVICE_ID.wal
  // ("" : none, acknowledgements are volatile).
  std::string wal_dir;
  FsyncPolicy fsync = FsyncPolicy::kAlways;
  // A session's map (net/session_map.h) is written here when the device says goodbye
  // and, for every session, at Shutdown ("" : never).
  std::string export_dir;
  // Admission (net/admission.h): null admits any device (csslam_server then listens on
  // loopback only); otherwise a Hello must carry its device's token.
  std::shared_ptr<const TokenTable> tokens;
};

struct RecoverySummary {
  int sessions = 0;          ///< restored
  int steps = 0;             ///< restored, over all sessions
  int cut_tails = 0;         ///< logs whose torn or corrupt end was cut
  int unreadable_logs = 0;   ///< set aside as DEVICE_ID.wal.unreadable
  int imported_maps = 0;
};

// The server's end of the link: one Session per device id, created on its Hello with
// the device's configuration, resumed when the device reconnects, freed on its Bye.
// Sessions share nothing.
class OffloadService final : public v1::Offload::Service {
 public:
  explicit OffloadService(const OffloadServiceOptions& options);
  ~OffloadService() override;

  grpc::Status Connect(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream) override;

  // Before serving: restores every session of the write-ahead log directory (a torn or
  // corrupt end of a log is reported and cut), then, from `import_dir` ("" : none), the
  // saved maps of devices that have no log. Logged as it goes.
  Status Recover(const std::string& import_dir, RecoverySummary* summary);
  // Refuses new devices, ends every stream and stops every session (each finishes
  // the cycle it is in), writing each one's map to the export directory. Then shut the
  // grpc::Server down.
  void Shutdown();
  std::vector<std::pair<std::string, SessionStats>> Stats() const;

 private:
  struct Entry {
    std::shared_ptr<Session> session;
    std::string config_key;
    grpc::ServerContext* attached = nullptr;  // the stream using it, if any
    int generation = 0;
  };
  // Finds or creates the session of a validated Hello; "" or why it is refused.
  std::string OpenSession(const v1::Hello& hello, grpc::ServerContext* context,
                          std::shared_ptr<Session>* session, bool* resumed,
                          int* generation);
  void Detach(const std::string& device_id, int generation, bool close);
  // A new session (with a new log when there is a log directory); "" or why not.
  std::string NewSession(const v1::LogHeader& header, std::shared_ptr<Session>* session);
  // Writes a stopped session's map to the export directory (if any).
  void Export(Session* session);

  const OffloadServiceOptions options_;
  mutable std::mutex mutex_;
  std::map<std::string, Entry> sessions_;
  bool shutting_down_ = false;
};

// Logs one session's figures (at close and at shutdown).
void LogSessionStats(const std::string& device_id, const SessionStats& stats);

}  // namespace csslam

#endif  // CSSLAM_NET_OFFLOAD_SERVICE_H_
