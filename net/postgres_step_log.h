#ifndef CSSLAM_NET_POSTGRES_STEP_LOG_H_
#define CSSLAM_NET_POSTGRES_STEP_LOG_H_

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "base/status.h"
#include "net/session_log_store.h"

typedef struct pg_conn PGconn;
typedef struct pg_result PGresult;

namespace csslam {

// Session logs in PostgreSQL (libpq), for a fleet of servers behind a load balancer
// (README, "Deploying a fleet"). Its tables, created when absent:
//   csslam_sessions(device_id text primary key, header bytea, created timestamptz)
//   csslam_steps(device_id text, step integer, record bytea, primary key (device_id, step))
//   csslam_maps(device_id text primary key, g2o text, map text, saved timestamptz)
//   csslam_handovers(device_id text primary key, messages bytea)
// (`messages`: a serialized v1::HandOver, SaveUndelivered's, taken and deleted by the
// next Open; deleted with its session's log.)
// `header` and `record` hold the same serialized v1::LogRecord as a --wal_dir file's
// records (the file's length and CRC framing aside: the database checksums its own);
// `g2o` and `map`, the same text as an --export_dir's DEVICE_ID.g2o and DEVICE_ID.map.
//
// Durability: every Append is its own transaction, committed (synchronous_commit as
// the database is set: on by default) before it returns, so before the step's
// acknowledgement. Steps of several devices arriving together commit together:
// PostgreSQL flushes its WAL once for all the commits waiting on it (group commit;
// commit_delay widens the window).
//
// Ownership: each session's log has its own connection holding a session-level
// advisory lock on (kSessionLockClass, hashtext(device_id)). It is released when the
// log is destroyed, or by the database when the holder's connection drops (its
// process killed or its host gone: TCP keepalives bound how long that takes).
struct PostgresLogOptions {
  std::string conninfo;           ///< a libpq URI (postgresql://...) or key=value string
  int connect_timeout_s = 5;
  int keepalives_idle_s = 5;      ///< a silent peer is probed after this long...
  int keepalives_interval_s = 2;  ///< ...every this long, and given up after 3 probes
  // Open waits this long for a session held by another server (a draining one hands
  // it over in a fraction of a second) before saying `busy`; Create never waits.
  double lock_wait_s = 2.0;
  // A session's log whose connection is lost (the database restarted, or a standby
  // was promoted and the conninfo lists it too: host=A,B target_session_attrs=
  // read-write) connects again and takes its session back for this long before the
  // step's Append fails; the step waits meanwhile.
  double reconnect_s = 10.0;
  bool IsValid(std::string* error) const;
};

// `conninfo` as it may be logged: a password in it replaced by "***".
std::string RedactConninfo(const std::string& conninfo);

class PostgresLogStore final : public SessionLogStore {
 public:
  // Connects and creates the tables if absent. An error names the database (sans
  // password) and gives libpq's or the server's message.
  static Status Connect(const PostgresLogOptions& options,
                        std::unique_ptr<PostgresLogStore>* store);
  ~PostgresLogStore() override;
  PostgresLogStore(const PostgresLogStore&) = delete;
  PostgresLogStore& operator=(const PostgresLogStore&) = delete;

  const std::string& where() const override { return where_; }
  Status Create(const v1::LogHeader& header, std::unique_ptr<StepLog>* log,
                bool* busy) override;
  Status Open(const std::string& device_id, const CodecLimits& limits, Stored* stored,
              std::unique_ptr<StepLog>* log, bool* busy) override;
  Status SaveUndelivered(const std::string& device_id,
                         const v1::HandOver& undelivered) override;
  Status Remove(const std::string& device_id) override;
  Status SaveMap(const std::string& device_id, const std::string& g2o,
                 const std::string& map) override;
  Status LoadMap(const std::string& device_id, bool* found, std::string* g2o,
                 std::string* map) override;

 private:
  PostgresLogStore(PostgresLogOptions options, std::string where, PGconn* control);
  // Runs `sql` on the control connection (control_mutex_ held), once more on a fresh
  // connection when it had broken (a restart, a failover).
  // `binary`: which of `params` are bytea (sent as they are), by index.
  PGresult* ControlExec(const char* sql, const std::vector<std::string>& params,
                        const std::vector<bool>& binary = {});
  const PostgresLogOptions options_;
  const std::string where_;
  std::mutex control_mutex_;
  PGconn* const control_;  // Remove, SaveMap, LoadMap; guarded by control_mutex_
};

}  // namespace csslam

#endif  // CSSLAM_NET_POSTGRES_STEP_LOG_H_
