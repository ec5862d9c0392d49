#include "net/postgres_step_log.h"

#include <libpq-fe.h>

#include <glog/logging.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <regex>
#include <thread>
#include <utility>
#include <vector>

namespace csslam {
namespace {

// The advisory-lock key spaces of csslam ("CSSL", "CSSC"): a session's owner holds
// (kSessionLockClass, hashtext(device_id)); table creation runs under kSchemaLockClass.
constexpr int kSessionLockClass = 0x4353534c;
constexpr int kSchemaLockClass = 0x43535343;
// As the file log's (net/step_log.cc): the header record says which format follows.
constexpr std::uint32_t kLogFormatVersion = 1;

constexpr char kSchema[] =
    "BEGIN;"
    "SELECT pg_advisory_xact_lock(1129534275, 0);"  // kSchemaLockClass: one creator at a time
    "CREATE TABLE IF NOT EXISTS csslam_sessions ("
    "  device_id text PRIMARY KEY,"
    "  header bytea NOT NULL,"
    "  created timestamptz NOT NULL DEFAULT now());"
    "CREATE TABLE IF NOT EXISTS csslam_steps ("
    "  device_id text NOT NULL REFERENCES csslam_sessions (device_id) ON DELETE CASCADE,"
    "  step integer NOT NULL,"
    "  record bytea NOT NULL,"
    "  PRIMARY KEY (device_id, step));"
    "CREATE TABLE IF NOT EXISTS csslam_maps ("
    "  device_id text PRIMARY KEY,"
    "  g2o text NOT NULL,"
    "  map text NOT NULL,"
    "  saved timestamptz NOT NULL DEFAULT now());"
    "CREATE TABLE IF NOT EXISTS csslam_handovers ("
    "  device_id text PRIMARY KEY REFERENCES csslam_sessions (device_id) ON DELETE CASCADE,"
    "  messages bytea NOT NULL);"
    "COMMIT;";
static_assert(kSchemaLockClass == 1129534275, "kSchema names kSchemaLockClass");

// libpq's messages end with a newline.
std::string Trim(std::string text) {
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  return text;
}

// A PGresult freed on scope exit.
class Result {
 public:
  explicit Result(PGresult* result) : result_(result) {}
  ~Result() { PQclear(result_); }
  Result(const Result&) = delete;
  Result& operator=(const Result&) = delete;
  PGresult* get() const { return result_; }
  bool is(ExecStatusType status) const { return PQresultStatus(result_) == status; }
  std::string error(PGconn* conn) const {
    const char* message = result_ == nullptr ? "" : PQresultErrorMessage(result_);
    return Trim(message != nullptr && *message != '\0' ? message : PQerrorMessage(conn));
  }

 private:
  PGresult* const result_;
};

// One parameter of a statement: text, or binary (bytea).
struct Param {
  std::string value;
  bool binary = false;
};

// Runs `sql` with `params`; results in binary when `binary_results`.
PGresult* Exec(PGconn* conn, const char* sql, const std::vector<Param>& params,
               bool binary_results = false) {
  std::vector<const char*> values;
  std::vector<int> lengths;
  std::vector<int> formats;
  for (const Param& p : params) {
    values.push_back(p.value.data());
    lengths.push_back(static_cast<int>(p.value.size()));
    formats.push_back(p.binary ? 1 : 0);
  }
  return PQexecParams(conn, sql, static_cast<int>(params.size()), nullptr, values.data(),
                      lengths.data(), formats.data(), binary_results ? 1 : 0);
}

std::int32_t BigEndianInt32(const char* bytes) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v = (v << 8) | static_cast<unsigned char>(bytes[i]);
  return static_cast<std::int32_t>(v);
}

// A new connection (`what` names its use in errors).
Status NewConnection(const PostgresLogOptions& options_, const std::string& where_,
                     const std::string& what, PGconn** conn) {
  const std::string timeout = std::to_string(options_.connect_timeout_s);
  const std::string idle = std::to_string(options_.keepalives_idle_s);
  const std::string interval = std::to_string(options_.keepalives_interval_s);
  // Ours first: what the operator's string says overrides them (expand_dbname).
  const char* keywords[] = {"connect_timeout", "keepalives", "keepalives_idle",
                            "keepalives_interval", "keepalives_count", "application_name",
                            "options", "dbname", nullptr};
  const char* values[] = {timeout.c_str(), "1", idle.c_str(), interval.c_str(), "3",
                          "csslam_server", "-c client_min_messages=warning",
                          options_.conninfo.c_str(), nullptr};
  PGconn* c = PQconnectdbParams(keywords, values, /*expand_dbname=*/1);
  if (c == nullptr || PQstatus(c) != CONNECTION_OK) {
    const std::string message = c == nullptr ? "out of memory" : Trim(PQerrorMessage(c));
    PQfinish(c);
    return Status::Error("cannot connect to " + where_ + " (" + what + "): " + message);
  }
  *conn = c;
  return Status::Ok();
}

// A connection holding the advisory lock of `device_id`; `busy` when another holds it
// (still, after `wait_s`).
Status Own(const PostgresLogOptions& options_, const std::string& where_,
           const std::string& device_id, double wait_s, PGconn** conn, bool* busy) {
  *busy = false;
  PGconn* c = nullptr;
  Status status = NewConnection(options_, where_, "the log of " + device_id, &c);
  if (!status.ok()) return status;
  const std::vector<Param> key = {{std::to_string(kSessionLockClass)}, {device_id}};
  bool held = false;
  std::string problem;
  if (wait_s > 0.0) {
    // Waits in the database, so that the lock is ours the moment its holder lets go;
    // lock_timeout bounds the wait (then 55P03, lock_not_available) and is reset after.
    const std::string timeout =
        "SET lock_timeout = " + std::to_string(std::max(1, static_cast<int>(wait_s * 1000)));
    const Result set(PQexec(c, timeout.c_str()));
    if (!set.is(PGRES_COMMAND_OK)) {
      problem = set.error(c);
    } else {
      const Result locked(Exec(c, "SELECT pg_advisory_lock($1::integer, hashtext($2))", key));
      const char* state = PQresultErrorField(locked.get(), PG_DIAG_SQLSTATE);
      held = locked.is(PGRES_TUPLES_OK);
      if (!held && !(state != nullptr && std::string(state) == "55P03")) {
        problem = locked.error(c);
      }
      const Result reset(PQexec(c, "SET lock_timeout = 0"));
      if (problem.empty() && !reset.is(PGRES_COMMAND_OK)) problem = reset.error(c);
    }
  } else {
    const Result locked(
        Exec(c, "SELECT pg_try_advisory_lock($1::integer, hashtext($2))", key));
    if (!locked.is(PGRES_TUPLES_OK) || PQntuples(locked.get()) != 1) {
      problem = locked.error(c);
    } else {
      held = std::string(PQgetvalue(locked.get(), 0, 0)) == "t";
    }
  }
  if (!problem.empty()) {
    status = Status::Error(where_ + ": cannot lock the session of " + device_id + ": " + problem);
  } else if (!held) {
    *busy = true;
    status = Status::Error("the session of " + device_id + " is held by another server of " +
                           where_);
  } else {
    const Result prepared(PQprepare(
        c, "csslam_append",
        "INSERT INTO csslam_steps (device_id, step, record) VALUES ($1, $2::integer, $3)", 3,
        nullptr));
    if (!prepared.is(PGRES_COMMAND_OK)) {
      status = Status::Error(where_ + ": cannot prepare the log of " + device_id + ": " +
                             prepared.error(c));
    }
  }
  if (!status.ok()) {
    PQfinish(c);
    return status;
  }
  *conn = c;
  return Status::Ok();
}

// One session's log: its own connection, holding the session's advisory lock.
class PostgresStepLog final : public StepLog {
 public:
  PostgresStepLog(PGconn* conn, std::string device_id, std::string name,
                  PostgresLogOptions options, std::string where)
      : conn_(conn),
        device_id_(std::move(device_id)),
        name_(std::move(name)),
        options_(std::move(options)),
        where_(std::move(where)) {}
  ~PostgresStepLog() override { PQfinish(conn_); }
  const std::string& path() const override { return name_; }

  Status Append(const StepMessage& step) override {
    bool lost = false;
    Status status = Insert(step, &lost);
    if (status.ok() || !lost) return status;
    // The connection is gone (the database restarted, or failed over to a promoted
    // standby that the conninfo names too): connect again, take the session back and
    // check that the database holds every step before this one, retrying for
    // reconnect_s; then insert it (unless it was committed before the connection went).
    const auto give_up = std::chrono::steady_clock::now() +
                         std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                             std::chrono::duration<double>(options_.reconnect_s));
    std::string why;
    while (true) {
      int stored = -1;
      const Status back = Reconnect(&stored);
      if (back.ok()) {
        if (stored == step.step + 1) return Status::Ok();  // it was committed
        if (stored == step.step) return Insert(step, &lost);
        return Status::Error(status.message() + "; after reconnecting, " + where_ + " holds " +
                             std::to_string(stored) + " steps of device " + device_id_ +
                             ", the session " + std::to_string(step.step) +
                             ": acknowledged steps are missing (an asynchronous standby?)");
      }
      why = back.message();
      if (std::chrono::steady_clock::now() >= give_up) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    return Status::Error(status.message() + "; reconnecting for " +
                         std::to_string(options_.reconnect_s) + " s failed: " + why);
  }

 private:
  // `lost`: it failed because the connection did (not a refusal of the row).
  Status Insert(const StepMessage& step, bool* lost) {
    *lost = false;
    v1::LogRecord record;
    ToProto(step, record.mutable_step());
    Param payload{"", true};
    if (!record.SerializeToString(&payload.value)) {
      return Status::Error(name_ + ": step " + std::to_string(step.step) + " cannot be serialized");
    }
    const std::string step_text = std::to_string(step.step);
    const char* values[] = {device_id_.c_str(), step_text.c_str(), payload.value.data()};
    const int lengths[] = {0, 0, static_cast<int>(payload.value.size())};
    const int formats[] = {0, 0, 1};
    // Autocommit: the INSERT is a transaction, committed when this returns.
    const Result inserted(PQexecPrepared(conn_, "csslam_append", 3, values, lengths, formats, 0));
    if (!inserted.is(PGRES_COMMAND_OK)) {
      // libpq's own connection errors carry no SQLSTATE; the server's say 08xxx
      // (connection exception) or 57P0x (shut down, crashed, starting).
      const char* state =
          inserted.get() == nullptr ? nullptr : PQresultErrorField(inserted.get(), PG_DIAG_SQLSTATE);
      const std::string code = state == nullptr ? "" : state;
      *lost = PQstatus(conn_) != CONNECTION_OK || code.empty() || code.rfind("08", 0) == 0 ||
              code.rfind("57P", 0) == 0;
      return Status::Error(name_ + ": cannot log step " + std::to_string(step.step) + ": " +
                           inserted.error(conn_));
    }
    return Status::Ok();
  }

  // A new connection owning the session (advisory locks do not survive a failover),
  // in place of the broken one; `stored`: the steps the database holds.
  Status Reconnect(int* stored) {
    PGconn* fresh = nullptr;
    bool busy = false;
    Status status = Own(options_, where_, device_id_, options_.lock_wait_s, &fresh, &busy);
    if (!status.ok()) return status;
    const Result count(Exec(fresh, "SELECT count(*) FROM csslam_steps WHERE device_id = $1",
                            {{device_id_}}));
    if (!count.is(PGRES_TUPLES_OK) || PQntuples(count.get()) != 1) {
      status = Status::Error(where_ + ": cannot count the steps of " + device_id_ + ": " +
                             count.error(fresh));
      PQfinish(fresh);
      return status;
    }
    *stored = std::stoi(PQgetvalue(count.get(), 0, 0));
    PQfinish(conn_);
    conn_ = fresh;
    LOG(WARNING) << name_ << ": reconnected (the connection was lost); " << *stored
                 << " steps stored";
    return Status::Ok();
  }

  PGconn* conn_;
  const std::string device_id_;
  const std::string name_;
  const PostgresLogOptions options_;
  const std::string where_;
};

}  // namespace

bool PostgresLogOptions::IsValid(std::string* error) const {
  if (conninfo.empty()) {
    *error = "no database (conninfo)";
    return false;
  }
  if (connect_timeout_s < 1 || keepalives_idle_s < 1 || keepalives_interval_s < 1) {
    *error = "connect_timeout_s, keepalives_idle_s and keepalives_interval_s must be >= 1";
    return false;
  }
  if (!(lock_wait_s >= 0.0) || lock_wait_s > 3600.0) {
    *error = "lock_wait_s must be in [0, 3600]";
    return false;
  }
  if (!(reconnect_s >= 0.0) || reconnect_s > 3600.0) {
    *error = "reconnect_s must be in [0, 3600]";
    return false;
  }
  return true;
}

std::string RedactConninfo(const std::string& conninfo) {
  // postgresql://user:secret@host/db -> postgresql://user:***@host/db
  static const std::regex uri_password(R"(^(postgres(?:ql)?://[^:@/]*):[^@/]*@)");
  // password=secret (key=value strings, URI query parameters)
  static const std::regex key_password(R"((password\s*=\s*)('[^']*'|[^\s&]+))");
  std::string redacted = std::regex_replace(conninfo, uri_password, "$1:***@");
  return std::regex_replace(redacted, key_password, "$1***");
}

PostgresLogStore::PostgresLogStore(PostgresLogOptions options, std::string where,
                                   PGconn* control)
    : options_(std::move(options)), where_(std::move(where)), control_(control) {}

PostgresLogStore::~PostgresLogStore() { PQfinish(control_); }

Status PostgresLogStore::Connect(const PostgresLogOptions& options,
                                 std::unique_ptr<PostgresLogStore>* store) {
  std::string invalid;
  if (!options.IsValid(&invalid)) return Status::Error("PostgresLogOptions: " + invalid);
  std::unique_ptr<PostgresLogStore> created(
      new PostgresLogStore(options, "the database " + RedactConninfo(options.conninfo), nullptr));
  PGconn* control = nullptr;
  Status status =
      NewConnection(created->options_, created->where_, "the server's connection", &control);
  if (!status.ok()) return status;
  const Result schema(PQexec(control, kSchema));
  if (!schema.is(PGRES_COMMAND_OK)) {
    status = Status::Error(created->where_ + ": cannot create the tables csslam_sessions and "
                           "csslam_steps, csslam_maps: " + schema.error(control));
    PQfinish(control);
    return status;
  }
  store->reset(new PostgresLogStore(options, created->where_, control));
  return Status::Ok();
}

Status PostgresLogStore::Create(const v1::LogHeader& header, std::unique_ptr<StepLog>* log,
                                bool* busy) {
  const std::string& id = header.device_id();
  PGconn* c = nullptr;
  Status status = Own(options_, where_, id, /*wait_s=*/0.0, &c, busy);
  if (!status.ok()) return status;
  v1::LogRecord record;
  *record.mutable_header() = header;
  record.mutable_header()->set_format_version(kLogFormatVersion);
  Param bytes{"", true};
  record.SerializeToString(&bytes.value);
  // One transaction: the old log is gone only when the new header is in.
  const char* steps[] = {"BEGIN", "DELETE FROM csslam_sessions WHERE device_id = $1",
                         "INSERT INTO csslam_sessions (device_id, header) VALUES ($1, $2)",
                         "COMMIT"};
  for (const char* sql : steps) {
    std::vector<Param> params;
    if (sql[0] == 'D') params = {{id}};
    if (sql[0] == 'I') params = {{id}, bytes};
    const Result done(Exec(c, sql, params));
    if (!done.is(PGRES_COMMAND_OK)) {
      status = Status::Error(where_ + ": cannot create the log of " + id + ": " + done.error(c));
      PQfinish(c);
      return status;
    }
  }
  log->reset(new PostgresStepLog(c, id, where_ + " device " + id, options_, where_));
  return Status::Ok();
}

Status PostgresLogStore::Open(const std::string& device_id, const CodecLimits& limits,
                              Stored* stored, std::unique_ptr<StepLog>* log, bool* busy) {
  *stored = Stored();
  PGconn* c = nullptr;
  Status status = Own(options_, where_, device_id, options_.lock_wait_s, &c, busy);
  if (!status.ok()) return status;
  const std::string name = where_ + " device " + device_id;
  auto fail = [&](const std::string& message) {
    PQfinish(c);
    return Status::Error(name + ": " + message);
  };
  const Result header(Exec(c, "SELECT header FROM csslam_sessions WHERE device_id = $1",
                           {{device_id}}, /*binary_results=*/true));
  if (!header.is(PGRES_TUPLES_OK)) return fail("cannot read the header: " + header.error(c));
  if (PQntuples(header.get()) == 0) {
    PQfinish(c);  // nothing stored, nothing held
    return Status::Ok();
  }
  v1::LogRecord record;
  if (!record.ParseFromArray(PQgetvalue(header.get(), 0, 0), PQgetlength(header.get(), 0, 0)) ||
      !record.has_header()) {
    return fail("the header is not a csslam log header");
  }
  if (record.header().format_version() != kLogFormatVersion) {
    return fail("log format version " + std::to_string(record.header().format_version()) +
                ", this server reads version " + std::to_string(kLogFormatVersion));
  }
  if (record.header().device_id() != device_id) {
    return fail("the header names device " + record.header().device_id());
  }
  stored->header = record.header();
  const Result rows(Exec(c, "SELECT step, record FROM csslam_steps WHERE device_id = $1 "
                            "ORDER BY step",
                         {{device_id}}, /*binary_results=*/true));
  if (!rows.is(PGRES_TUPLES_OK)) return fail("cannot read the steps: " + rows.error(c));
  const int n = PQntuples(rows.get());
  for (int k = 0; k < n; ++k) {
    const int row_step = BigEndianInt32(PQgetvalue(rows.get(), k, 0));
    StepMessage step;
    Status decoded = Status::Ok();
    v1::LogRecord step_record;
    if (row_step != k) {
      decoded = Status::Error("step " + std::to_string(row_step) + " where step " +
                              std::to_string(k) + " belongs");
    } else if (!step_record.ParseFromArray(PQgetvalue(rows.get(), k, 1),
                                           PQgetlength(rows.get(), k, 1)) ||
               !step_record.has_step()) {
      decoded = Status::Error("an undecodable record");
    } else {
      decoded = FromProto(step_record.step(), limits, &step);
      if (decoded.ok() && step.step != k) decoded = Status::Error("a record of another step");
    }
    if (!decoded.ok()) {
      stored->tail_problem = name + " at step " + std::to_string(k) + ": " + decoded.message();
      // As a file log is cut: what follows a bad record cannot be appended after.
      const Result cut(Exec(c, "DELETE FROM csslam_steps WHERE device_id = $1 AND step >= $2",
                            {{device_id}, {std::to_string(k)}}));
      if (!cut.is(PGRES_COMMAND_OK)) return fail("cannot delete the steps from " +
                                                 std::to_string(k) + ": " + cut.error(c));
      break;
    }
    stored->steps.push_back(std::move(step));
  }
  // Taken: a later restore must not send the same messages again.
  const Result handed(Exec(c, "DELETE FROM csslam_handovers WHERE device_id = $1 "
                              "RETURNING messages",
                           {{device_id}}, /*binary_results=*/true));
  if (!handed.is(PGRES_TUPLES_OK)) {
    return fail("cannot read what the previous server left: " + handed.error(c));
  }
  if (PQntuples(handed.get()) > 0 &&
      !stored->undelivered.ParseFromArray(PQgetvalue(handed.get(), 0, 0),
                                          PQgetlength(handed.get(), 0, 0))) {
    // Only a speed-up: the session is whole without it.
    LOG(WARNING) << name << ": what the previous server left is not a csslam hand-over; "
                 << "ignored";
    stored->undelivered.Clear();
  }
  stored->found = true;
  log->reset(new PostgresStepLog(c, device_id, name, options_, where_));
  return Status::Ok();
}

PGresult* PostgresLogStore::ControlExec(const char* sql, const std::vector<std::string>& params,
                                        const std::vector<bool>& binary) {
  std::vector<Param> values;
  for (size_t k = 0; k < params.size(); ++k) {
    values.push_back({params[k], k < binary.size() && binary[k]});
  }
  if (PQstatus(control_) != CONNECTION_OK) PQreset(control_);
  PGresult* result = Exec(control_, sql, values);
  const ExecStatusType status = PQresultStatus(result);
  if ((status == PGRES_COMMAND_OK || status == PGRES_TUPLES_OK) ||
      PQstatus(control_) == CONNECTION_OK) {
    return result;
  }
  PQclear(result);
  PQreset(control_);
  return Exec(control_, sql, values);
}

Status PostgresLogStore::SaveUndelivered(const std::string& device_id,
                                         const v1::HandOver& undelivered) {
  std::string bytes;
  undelivered.SerializeToString(&bytes);
  std::lock_guard<std::mutex> lock(control_mutex_);
  const Result saved(ControlExec("INSERT INTO csslam_handovers (device_id, messages) "
                                 "VALUES ($1, $2) ON CONFLICT (device_id) DO UPDATE SET "
                                 "messages = EXCLUDED.messages",
                                 {device_id, bytes}, {false, true}));
  if (!saved.is(PGRES_COMMAND_OK)) {
    return Status::Error(where_ + ": cannot keep what " + device_id +
                         "'s session had not sent: " + saved.error(control_));
  }
  return Status::Ok();
}

Status PostgresLogStore::Remove(const std::string& device_id) {
  std::lock_guard<std::mutex> lock(control_mutex_);
  const Result removed(ControlExec("DELETE FROM csslam_sessions WHERE device_id = $1", {device_id}));
  if (!removed.is(PGRES_COMMAND_OK)) {
    return Status::Error(where_ + ": cannot delete the log of " + device_id + ": " +
                         removed.error(control_));
  }
  return Status::Ok();
}

Status PostgresLogStore::SaveMap(const std::string& device_id, const std::string& g2o,
                                 const std::string& map) {
  std::lock_guard<std::mutex> lock(control_mutex_);
  const Result saved(ControlExec("INSERT INTO csslam_maps (device_id, g2o, map) VALUES ($1, $2, $3) "
                                 "ON CONFLICT (device_id) DO UPDATE SET g2o = EXCLUDED.g2o, "
                                 "map = EXCLUDED.map, saved = now()",
                                 {device_id, g2o, map}));
  if (!saved.is(PGRES_COMMAND_OK)) {
    return Status::Error(where_ + ": cannot save the map of " + device_id + ": " +
                         saved.error(control_));
  }
  return Status::Ok();
}

Status PostgresLogStore::LoadMap(const std::string& device_id, bool* found, std::string* g2o,
                                 std::string* map) {
  *found = false;
  std::lock_guard<std::mutex> lock(control_mutex_);
  const Result loaded(ControlExec("SELECT g2o, map FROM csslam_maps WHERE device_id = $1", {device_id}));
  if (!loaded.is(PGRES_TUPLES_OK)) {
    return Status::Error(where_ + ": cannot read the map of " + device_id + ": " +
                         loaded.error(control_));
  }
  if (PQntuples(loaded.get()) == 0) return Status::Ok();
  g2o->assign(PQgetvalue(loaded.get(), 0, 0), PQgetlength(loaded.get(), 0, 0));
  map->assign(PQgetvalue(loaded.get(), 0, 1), PQgetlength(loaded.get(), 0, 1));
  *found = true;
  return Status::Ok();
}

}  // namespace csslam
