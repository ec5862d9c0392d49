#ifndef CSSLAM_NET_SESSION_H_
#define CSSLAM_NET_SESSION_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "datasets/pose_graph.h"
#include "base/status.h"
#include "net/proto/csslam.pb.h"
#include "net/step_log.h"
#include "net/step_validator.h"
#include "offload/server.h"

namespace csslam {

struct SessionOptions {
  // Every message down is held this long before it may be written (a slow link,
  // for tests and experiments).
  double link_delay_s = 0.0;
  // Messages waiting for the device (it is slow or disconnected). Beyond it the oldest
  // summary is dropped first: a newer one supersedes it.
  int max_outbound = 256;
  // Catch-up: steps the device had produced before it connected, more than
  // `catch_up_lag_steps` before that point (a resend after a long outage, a whole
  // history after a server restart), are fed to the server in chunks, as they first
  // came, so that the rebuilt history converges as the original did instead of one
  // cold solve of everything. A chunk is a quarter of the steps still to replay, at
  // least `catch_up_chunk_steps`. Their summaries and packages are not sent: the
  // device has moved on and would refuse them as stale or as naming separators it
  // no longer holds.
  // Steps received but not yet given to the server (a replay arrives at wire speed);
  // a device that sends more is refused rather than let grow without bound.
  int max_inbound_steps = 20000;
  int catch_up_lag_steps = 20;
  int catch_up_chunk_steps = 10;
  // A restored history (Restore: a log paged in after a failover or a restart, a
  // loaded map) is replayed in ONE cycle, solved once over all its steps, and that
  // cycle's summary goes to the device unless the device is more than
  // catch_up_lag_steps past it; the loop-closure packages of the device's steps after
  // it wait for that cycle, so that they are built on the restored history rather
  // than on an empty graph (before, it went in catch-up chunks like any replay:
  // bench/RESULTS.md, "Fleet (issue 26)", round 4).
  // ... and that cycle waits this long at most for the device's first Hello and the
  // steps it resends after it (those it took since the log's last), so that they are
  // in it too; they come at once after the Welcome (the resend is taken as complete
  // once the Hello's steps are in and none has come for 30 ms). A session restored at a server's
  // start, before its device is back, replays without them when it is over.
  double restore_resend_wait_s = 0.3;
  // A fixed server time, in steps (0: off, each message goes when ready): the summary
  // of server step s, and the loop-closure package of step s, are held until the
  // device's step s + summary_hold_steps - 1 has arrived and half the time between its
  // last two steps has passed (a device reads its inbox right after sending a step:
  // what that step released must not race that read), so that a device taking steps
  // on its clock applies them at its step s + summary_hold_steps exactly (unless the
  // cycle is later still), whatever the machine's load. For reproducible comparisons
  // (scripts/fleet_test.sh), as the simulation's fixed server time; acks are not held.
  // Steps that arrive together (a resend after a reconnect) are then given to the
  // server one per cycle from the first whose summary can still land on its step, so
  // that each lands where it would have; the steps before it, late already, go in
  // one cycle (a restored history's replay too: it ends at that step).
  int summary_hold_steps = 0;
  // The device does not acknowledge summaries: the last ones written to a stream that a
  // proxy or a crash cut may never reach it. The session keeps this many of the
  // summaries it sent before the last one (and hands them over with the last one,
  // HandOver.sent_summaries), so that a resume whose Hello names one of them as the
  // device's last sends the ones after it again, first, and keeps what is queued
  // (Attach). 0: only the last one sent counts; a device that lost it waits for the
  // step after its Hello's. Each is a whole summary (a marginal on the separators).
  int resent_summaries = 4;
};

struct SessionStats {
  int steps_received = 0;
  int duplicate_steps = 0;  ///< resent steps the session already had (ignored)
  int cycles = 0;
  int summaries = 0;
  int packages = 0;
  int outbound_dropped = 0;
  int caught_up_steps = 0;        ///< fed in catch-up chunks
  // The restored history's replay in one cycle (SessionOptions::restore_resend_wait_s):
  // its wall time, 0 if none.
  double restore_cycle_s = 0.0;
  int restore_cycle_steps = 0;       ///< ... the steps it integrated (restored and resent)
  int restore_cycle_iterations = 0;  ///< ... its solve's iterations
  double restore_cycle_solve_s = 0.0;  ///< ... of which the solve (the rest: the summary)
  int suppressed_summaries = 0;   ///< catch-up cycles: none computed, or outdated when done
  // Summaries queued or built for a device before it resumed (Attach), not sent.
  int resume_discarded_summaries = 0;
  int suppressed_packages = 0;  ///< of a replay, or dropped by a front end far behind
  int covered_packages_skipped = 0;  ///< not built: a finished cycle covered the step
  // Summaries and packages another server built and had not sent when it handed the
  // session over (Deliver), queued for the device; and this session's own summaries
  // not sent because one of those covers their step.
  int delivered_for_previous_server = 0;
  int superseded_by_delivered = 0;
  // Resumes whose device had received the summary that what was queued for it was
  // built after (Attach): nothing discarded, no wait for the step after the Hello's.
  int resumes_continued = 0;
  // Summaries sent again at such a resume: sent before it, after the device's last.
  int summaries_resent = 0;
  // Temporal SE(2): summaries queued before a resume (or built from the steps before
  // it) not sent because the device's newest held list lacks one of their separators
  // (it marginalized it offline, at its memory bound: it would refuse the summary).
  int resume_outdated_summaries = 0;
  int restored_steps = 0;   ///< from a write-ahead log or a saved map, at start
  int logged_steps = 0;     ///< appended to the write-ahead log (acknowledged durably)
  int log_errors = 0;       ///< appends that failed: the log was given up, acks volatile
  double cycle_time_total_s = 0.0;
  double cycle_time_max_s = 0.0;
  double package_time_total_s = 0.0;  ///< front-end wall time of the packages sent
  double package_time_max_s = 0.0;
};

// One device's session: its own Server (full history, map) and two threads with a
// queue each. The back end gives every step that has arrived to the Server and runs
// Server::RunCycle whenever steps are waiting, then queues the summary; the front end
// builds each step's loop-closure package (Server::LoopClosurePackageFor) and queues
// it, even while a cycle runs. Neither waits for the other: a burst of expensive
// packages never holds steps back from the next cycle.
// The gRPC threads only enqueue and dequeue, so they never wait on a cycle, and one
// device's slow link or slow cycles never stall another's session.
//
// Durability: with a write-ahead log (net/step_log.h) every accepted step is appended
// before its Ack, and the Ack says durable; the session also keeps its steps, so that
// it can write its whole map (net/session_map.h) when it ends.
class Session {
 public:
  // `header`: the device id and configuration, as logged and saved with the map.
  // `log`: the write-ahead log to append to (none: acks are volatile).
  Session(const v1::LogHeader& header, VariableType type, const ServerOptions& server_options,
          const SessionOptions& options, std::unique_ptr<StepLog> log = nullptr);
  ~Session();  // Stop()
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  // A step from the device. Steps must come in order; one the session already has
  // (a resend after a reconnect) is ignored, a gap is an error. Never blocks on the
  // server (it may wait on the disk, by the log's fsync policy). Queues an Ack.
  Status Accept(StepMessage step);
  // Before any Accept: the steps 0 .. n-1 of a recovered log or a loaded map (not
  // logged again, not acknowledged). They are a replay: one cycle with the device's
  // resend after its first Attach, its summary sent unless the device is far past it
  // (SessionOptions::restore_resend_wait_s). Checked like any step: the first that fails ends the
  // restore there, and the error says which (`*restored` steps were taken).
  Status Restore(std::vector<StepMessage> steps, int* restored);
  // After Restore, before the first Attach: the messages the server that had the
  // session before did not send (its Undelivered), queued as if built here: each goes
  // on the step it was due (summary_hold_steps), and a summary the device's resume
  // makes this server discard (Attach) is discarded as well. The replay's own summaries
  // of the steps they cover are not sent (the replay's cycle then takes the steps
  // through the first they do not cover, and summarizes only if it reaches it), so
  // that the device misses none of the old server's last summaries and the replay has
  // as many steps more to finish in.
  void Deliver(const v1::HandOver& undelivered);
  // After Halt or Stop: the summaries and loop-closure packages built for the device and not
  // yet sent (held for its later steps, or queued behind a stream that ended), for the
  // server that takes the session over (Deliver), with what they were built after
  // (HandOver.previous_summary_step: see Attach). Acks are not in it.
  v1::HandOver Undelivered() const;
  int next_expected_step() const;
  // A new stream takes over the session's messages down; returns its generation.
  // `device_next_step`: the step the device will produce next (steps before it that
  // the session lacks are a replay); `device_summary_step`: the server step of the last
  // summary the device received (Hello.last_summary_step; nullopt: none, or not said).
  // A device past step 0 has resumed. Where the server's record of what the device
  // holds matters (Server::DeviceResumed: spatial separators, SE(3) devices), what is
  // queued for it is kept if the device has received every summary sent to it on the
  // record the queued ones were built on: that record (this session's server's, or at
  // the first Attach after Deliver the handing-over server's) came from the device's
  // held lists and nothing of it has been sent yet, or the device names as its last
  // summary the last one sent, or one of the SessionOptions::resent_summaries sent
  // before it (those sent after that one are then sent again, first: the cut stream
  // lost them). The device then gets the same summaries in the same order as if its
  // old stream had not ended, and the record goes on (after a hand-over, from the
  // newest summary handed over). Otherwise the summaries still queued are discarded,
  // and none goes before the device's step device_next_step + 1 is in (the record
  // restarts from that step's held list).
  // A temporal SE(2) session (no record) keeps what is queued, but a summary of a step
  // before device_next_step goes only once the device's steps before it are in (its
  // resend) and if the newest of their held lists holds every separator it does not
  // reload: offline, at its memory bound, the device marginalizes its oldest poses, and
  // would refuse it as missing one (a step after that list may drop more: not seen).
  int Attach(int device_next_step, std::optional<int> device_summary_step = std::nullopt);
  // For the stream of generation `generation`: waits until a message down is due
  // (after the link delay) and takes it. False at `deadline`, when the session stops
  // or when a newer stream has attached (the caller then ends).
  bool PopOutbound(int generation, std::chrono::steady_clock::time_point deadline,
                   v1::ServerToDevice* out);
  bool stopped() const;
  // Stops and joins both threads (a running cycle is finished first).
  void Stop();
  // Stops without joining: no cycle or package is started after it, and it returns
  // once the back end's cycle in progress (if any) has queued its summary, without
  // waiting for the front end's package in progress (Stop joins both). For a hand-over
  // (Undelivered, then ReleaseLog): the cycle's summary would otherwise have to come
  // from the next server's replay, a whole solve later; a package of the same step
  // lands with that summary under a hold, and is only early loop closure without one.
  void Halt();
  // After Stop: integrates the steps still queued (one cycle) and writes the map,
  // DIR/DEVICE_ID.g2o and DIR/DEVICE_ID.map (net/session_map.h).
  Status ExportMap(const std::string& dir);
  // The same map as the two files' contents (for a database's table; after Stop).
  Status FormatMap(std::string* g2o, std::string* map);
  // The path of the write-ahead log ("" without one).
  std::string log_path() const;
  // Gives the write-ahead log up (closes it; a log store's ownership of the session
  // goes with it), so that another server may take the session over: after Stop and
  // the map's export at a shutdown, after Halt and Undelivered when a draining server
  // hands a session over (its map is the next server's to save). A step accepted
  // after it is acknowledged as not durable (the device keeps it for a resend).
  void ReleaseLog();

  const std::string& device_id() const { return device_id_; }
  SessionStats stats() const;

  // For tests: called on the back end's thread once a cycle has taken its steps (the
  // newest is `last_step`), before the server integrates them, with no lock held. It
  // may block (the cycle waits for it), so that a test can act during a given cycle.
  void SetCycleHookForTesting(std::function<void(int last_step)> hook);

 private:
  void FrontEnd();
  void BackEnd();
  // A step (or a summary of it) from a replay the device has long moved past.
  bool CatchingUp(int step) const;  // mutex_ held
  void Enqueue(v1::ServerToDevice message);  // mutex_ held

  // The server's variables at its estimate (back end, or after Stop).
  PoseGraph Estimate() const;
  // After Stop: the queued steps integrated (one cycle); every accepted step.
  std::vector<StepMessage> Settle();

  const v1::LogHeader header_;
  const std::string device_id_;
  const SessionOptions options_;
  const bool early_loop_closure_;
  Server server_;
  const bool record_decides_summaries_;  // Server::RecordDecidesSummaries
  const int device_window_;  // W (ServerOptions::separator_size), for DeviceHolds
  // Held by the back end around RunCycle. The front end's OnStep does not take it
  // (Server allows OnStep during a cycle); FrontEnd shows the one line that would.
  std::mutex server_mutex_;

  // Serializes Accept (a reconnecting device's old and new streams may both call it),
  // so that the log is appended in step order without holding mutex_ over the disk.
  mutable std::mutex accept_mutex_;
  std::unique_ptr<StepLog> log_;  // guarded by accept_mutex_; reset after an error
  StepValidator validator_;       // guarded by accept_mutex_

  mutable std::mutex mutex_;  // everything below
  std::vector<StepMessage> history_;  // every accepted step, for ExportMap
  std::condition_variable changed_;
  std::deque<StepMessage> inbound_;        // accepted, not yet given to a cycle
  std::deque<StepMessage> package_queue_;  // accepted, not yet seen by the front end
  int next_expected_ = 0;
  int catch_up_until_ = 0;  // steps before it are a replay
  int restored_until_ = 0;  // Restore's steps: 0 .. restored_until_ - 1
  bool restore_replayed_ = false;  // the restored history's one cycle has been taken
  std::chrono::steady_clock::time_point restored_at_;
  bool attached_ = false;   // a stream has attached (Attach) since the session began
  std::chrono::steady_clock::time_point attached_at_;  // the first Attach
  int resend_until_ = 0;    // the first Attach's device_next_step: steps before it are resent
  // The newest step a finished cycle has integrated (-1: none yet).
  int integrated_through_ = -1;
  int resumed_from_ = 0;    // a summary of an earlier server step is not sent (Attach)
  // The newest server step of a summary Deliver queued (-1: none): the session's own
  // summaries up to it are not sent.
  int delivered_through_ = -1;
  // What the summaries queued for the device were built after (Attach). kAny: on a
  // record from the device's held lists alone, none of it sent yet; kAfterSent: after
  // the last summary sent (sent_summary_); kUnknown: the server's record is to restart
  // at a resume (record_restarting_: until it returns its first summary after it). A
  // session starts kUnknown (its device may have resumed from another server) until a
  // first Attach at step 0.
  enum class Chain { kAny, kAfterSent, kUnknown };
  Chain chain_ = Chain::kUnknown;
  bool record_restarting_ = false;
  Server::KnownSummary sent_summary_;
  // kAfterSent: the last summaries sent on the record, oldest first, the last of them
  // sent_summary_'s (at most resent_summaries + 1; empty otherwise).
  std::deque<v1::ServerToDevice> sent_;
  // Deliver's: what the handed-over summaries were built after (unset: not known to
  // fit), and the newest of them (or that one), for the first Attach; the handing-over
  // server's last sent summaries (as sent_; may be empty).
  bool handover_pending_ = false;
  std::optional<int> handover_after_;
  Server::KnownSummary handover_previous_;
  Server::KnownSummary handover_newest_;
  std::deque<v1::ServerToDevice> handover_sent_;
  // At a resume whose device's last summary is sent[i] (not the last): the summaries
  // sent after it go again, first; sent keeps those through it. False if none is.
  bool ResendAfter(std::optional<int> device_summary_step,
                   std::deque<v1::ServerToDevice>* sent);  // mutex_ held
  struct Outbound {
    std::chrono::steady_clock::time_point due;  // after the link delay
    int hold_until = -1;  // due once next_expected_ reaches it (summary_hold_steps)
    // A summary of a step before held_check_until_ (Attach, temporal SE(2)): due once
    // next_expected_ reaches it, sent only if DeviceHolds.
    bool check_held = false;
    v1::ServerToDevice message;
  };
  int held_check_until_ = 0;
  // Whether the newest held list holds every separator `summary` does not reload, less
  // the poses the device's next step may marginalize: the summary is read after that
  // step at the earliest (a device reads its inbox right after sending a step), and at
  // its memory bound (DeviceOptions::max_variables, kDefaultMemoryBoundWindows W: Device::MarginalizeOldest) a
  // step pushes its oldest poses out. Counted as gone: as many of the held list's oldest
  // (by the step that brought them) as its next two steps could push out.
  bool DeviceHolds(const v1::Summary& summary) const;  // mutex_ held
  // The first message of outbound_ that may go now (outbound_.end() if none).
  std::deque<Outbound>::iterator FirstDue(std::chrono::steady_clock::time_point now);
  // When a held message may go (time_point::max() while it waits for a step).
  std::chrono::steady_clock::time_point ReleaseTime(const Outbound& message) const;
  std::deque<Outbound> outbound_;
  std::chrono::steady_clock::time_point last_arrival_;  // of the newest step
  std::chrono::steady_clock::duration step_gap_{};       // between the last two steps
  std::function<void(int)> cycle_hook_;  // SetCycleHookForTesting
  bool stopping_ = false;
  bool cycling_ = false;  // the back end has taken steps and not yet queued their summary
  int generation_ = 0;
  SessionStats stats_;
  std::thread front_;
  std::thread back_;
};

}  // namespace csslam

#endif  // CSSLAM_NET_SESSION_H_
