#ifndef CSSLAM_NET_SESSION_LOG_STORE_H_
#define CSSLAM_NET_SESSION_LOG_STORE_H_

#include <memory>
#include <string>
#include <vector>

#include "base/status.h"
#include "net/codec.h"
#include "net/proto/csslam.pb.h"
#include "net/step_log.h"
#include "offload/messages.h"

namespace csslam {

// Session logs kept outside the server (a database shared by a fleet), instead of
// files in a --wal_dir: a device's session is restored on whichever server the device
// reaches next. One server owns a session at a time: a StepLog handed out by Create
// or Open holds that ownership until it is destroyed (or its holder dies), and
// another server asking meanwhile is told `busy` (its device retries later).
// The implementation (net/postgres_step_log.h) is linked by csslam_server only.
class SessionLogStore {
 public:
  virtual ~SessionLogStore() = default;

  // Where the store is, for messages (never a password).
  virtual const std::string& where() const = 0;

  // Takes ownership of the session of `header`'s device and starts its log afresh
  // with the header (any stored log of that device is replaced).
  virtual Status Create(const v1::LogHeader& header, std::unique_ptr<StepLog>* log,
                        bool* busy) = 0;

  struct Stored {
    bool found = false;              ///< false: no log of the device (nothing is held)
    v1::LogHeader header;
    std::vector<StepMessage> steps;  ///< 0 .. n-1, decoded; a bad record ends them
    std::string tail_problem;        ///< why the steps stop early ("" when they do not)
    // What the server that had the session last left for its device (SaveUndelivered),
    // taken: a later Open no longer finds it.
    v1::HandOver undelivered;
  };
  // Takes ownership of the session of `device_id` and reads its stored log, to append
  // at its end (a bad record and what follows it are deleted, as a file is cut).
  virtual Status Open(const std::string& device_id, const CodecLimits& limits, Stored* stored,
                      std::unique_ptr<StepLog>* log, bool* busy) = 0;

  // Keeps (replaces) with the stored log what a server handing the session over had not
  // sent to its device (Session::Undelivered), for the next Open. Called while the
  // session's StepLog still holds it, before it is released.
  virtual Status SaveUndelivered(const std::string& device_id,
                                 const v1::HandOver& undelivered) = 0;

  // Deletes the stored log of a closed session (its device said goodbye and its map is
  // exported or not wanted). Called while the session's StepLog still holds it.
  virtual Status Remove(const std::string& device_id) = 0;

  // Saves (replaces) the map of a session: the contents of DEVICE_ID.g2o and
  // DEVICE_ID.map (net/session_map.h), committed when this returns.
  virtual Status SaveMap(const std::string& device_id, const std::string& g2o,
                         const std::string& map) = 0;
  // The map SaveMap saved last for `device_id` (`found` false: none), for a resuming
  // device whose log is gone (it said goodbye), on whichever server it reaches.
  virtual Status LoadMap(const std::string& device_id, bool* found, std::string* g2o,
                         std::string* map) = 0;
};

}  // namespace csslam

#endif  // CSSLAM_NET_SESSION_LOG_STORE_H_
