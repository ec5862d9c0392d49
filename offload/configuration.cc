#include "offload/configuration.h"

#include <sstream>
#include <vector>

namespace csslam {
namespace {

constexpr SparsificationMethod kBestSparsification = SparsificationMethod::kGlobalPriors;

}  // namespace

Status ParseConfiguration(const std::string& name, Configuration* c) {
  *c = Configuration();
  c->name = name;
  std::vector<std::string> parts;
  std::stringstream in(name);
  for (std::string part; std::getline(in, part, '+');) parts.push_back(part);
  if (parts.empty()) return Status::Error("empty configuration name");
  const std::string& base = parts[0];
  if (base == "fixed-lag" || base == "baseline") {
    if (parts.size() > 1) {
      return Status::Error("configuration '" + name + "': '" + base +
                           "' takes no +s or +lc");
    }
    c->uses_server = base == "baseline";
    c->device_mode = base == "baseline" ? DeviceOptions::Mode::kBaseline
                                        : DeviceOptions::Mode::kFixedLag;
    c->summary_kind = SummaryMessage::Kind::kBaseline;
    return Status::Ok();
  }
  if (base == "temporal") {
    c->policy = SeparatorPolicy::kTemporal;
  } else if (base == "spatial") {
    c->policy = SeparatorPolicy::kSpatial;
  } else {
    return Status::Error("unknown configuration '" + name +
                         "' (expected fixed-lag, baseline, temporal or spatial, the last "
                         "two with optional +s, +s:gp, +s:clt, +lc)");
  }
  for (size_t i = 1; i < parts.size(); ++i) {
    const std::string& p = parts[i];
    if (p == "s" || p == "s:gp" || p == "s:clt") {
      if (c->sparsification) {
        return Status::Error("configuration '" + name + "': +s given twice");
      }
      // Plain +s: the one that measures best by what is sparsified
      // (SummarySparsificationMethod), Global Priors on the paper's setting.
      c->sparsification = p == "s:clt"  ? SparsificationMethod::kChowLiuTree
                          : p == "s:gp" ? SparsificationMethod::kGlobalPriors
                                        : kBestSparsification;
      c->sparsification_by_manifold = p == "s";
    } else if (p == "lc") {
      if (c->early_loop_closure) {
        return Status::Error("configuration '" + name + "': +lc given twice");
      }
      c->early_loop_closure = true;
    } else {
      return Status::Error("configuration '" + name + "': unknown suffix '+" + p + "'");
    }
  }
  return Status::Ok();
}

Status ApplyConfiguration(const Configuration& configuration, int separator_size,
                          DeviceOptions* device, ServerOptions* server) {
  device->mode = configuration.device_mode;
  device->window_size = separator_size;
  ApplyConfiguration(configuration, server);
  server->separator_size = separator_size;
  std::string error;
  if (!device->IsValid(&error) || !server->IsValid(&error)) return Status::Error(error);
  return Status::Ok();
}

void ApplyConfiguration(const Configuration& configuration, ServerOptions* options) {
  options->policy = configuration.policy;
  options->summary_kind = configuration.summary_kind;
  options->early_loop_closure = configuration.early_loop_closure;
  options->sparsification = configuration.sparsification;
  options->sparsification_by_manifold = configuration.sparsification_by_manifold;
}

}  // namespace csslam
