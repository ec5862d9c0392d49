#ifndef CSSLAM_NET_CODEC_H_
#define CSSLAM_NET_CODEC_H_

#include <cstdint>

#include "base/status.h"
#include "offload/messages.h"
#include "net/proto/csslam.pb.h"

namespace csslam {

// The offload message structs <-> their protobuf form (net/proto/csslam.proto). Every
// field of every message is here, so a new field is a change to this file only.
// Decoding trusts nothing: sizes, counts, enum ranges and finiteness are checked and
// an error names the field and where it is ("summary.sparse_priors[3].gradient: ...").
// Semantic checks (separators held, PSD information, staleness) stay with the Device,
// which already makes them on every summary.

// Bounds on what a decoded message may hold (a hostile peer cannot make us allocate
// without limit; gRPC's message size limit bounds the rest).
struct CodecLimits {
  int max_items = 1 << 20;      ///< keys, edges, values, pieces per list
  int max_vector_size = 64;     ///< one value, measurement or information side
  int max_marginal_dimension = 4096;  ///< tangent dimension of one marginal
};

void ToProto(const Edge& edge, v1::Edge* out);
void ToProto(const LinearizedMarginal& marginal, v1::Marginal* out);
void ToProto(const StepMessage& step, v1::Step* out);
void ToProto(const SummaryMessage& summary, v1::Summary* out);
void ToProto(const LoopClosurePackage& package, v1::LoopClosure* out);

// `where` prefixes error messages (e.g. "step 12").
Status FromProto(const v1::Edge& in, const CodecLimits& limits, const std::string& where,
                 Edge* out);
Status FromProto(const v1::Marginal& in, const CodecLimits& limits,
                 const std::string& where, LinearizedMarginal* out);
Status FromProto(const v1::Step& in, const CodecLimits& limits, StepMessage* out);
Status FromProto(const v1::Summary& in, const CodecLimits& limits, SummaryMessage* out);
Status FromProto(const v1::LoopClosure& in, const CodecLimits& limits,
                 LoopClosurePackage* out);

// An integer from the wire as a VariableType, refusing values out of range.
Status VariableTypeFromWire(std::int32_t value, const std::string& where,
                            VariableType* type);

}  // namespace csslam

#endif  // CSSLAM_NET_CODEC_H_
