#ifndef CSSLAM_NET_TEST_TEST_MESSAGES_H_
#define CSSLAM_NET_TEST_TEST_MESSAGES_H_

// Wire messages the service tests send by hand.
#include <cstdint>
#include <string>

#include "net/proto/csslam.pb.h"

namespace csslam {

// A first Hello of device `id` (SE(2), temporal, W = 30, 5 server iterations).
inline v1::DeviceToServer TestHello(const std::string& id, const std::string& token = "") {
  v1::DeviceToServer m;
  v1::Hello* h = m.mutable_hello();
  h->set_protocol_version(v1::PROTOCOL_VERSION_CURRENT);
  h->set_device_id(id);
  h->set_token(token);
  h->mutable_config()->set_config("temporal");
  h->mutable_config()->set_variable_type(0);
  h->mutable_config()->set_separator_size(30);
  h->mutable_config()->set_server_iterations(5);
  h->mutable_config()->set_server_function_tolerance(1e-8);
  return m;
}

// Step k of one SE(2) pose (key k at x = k, held alone) and, when edge_to >= 0, a
// unit-information odometry edge k -> edge_to of measurement (1, 0, 0).
inline v1::DeviceToServer OnePoseStep(int k, std::int64_t edge_from = -1,
                                      std::int64_t edge_to = -1) {
  v1::DeviceToServer m;
  v1::Step* step = m.mutable_step();
  step->set_step(k);
  step->add_new_poses(k);
  step->mutable_file_values()->add_sizes(3);
  for (double v : {1.0 * k, 0.0, 0.0}) step->mutable_file_values()->add_data(v);
  step->add_held(k);
  if (edge_to >= 0) {
    v1::Edge* e = step->add_edges();
    e->set_id(0);
    e->set_from(edge_from);
    e->set_to(edge_to);
    for (double v : {1.0, 0.0, 0.0}) e->add_measurement(v);
    e->set_information_dim(3);
    for (double v : {1.0, 0.0, 0.0, 1.0, 0.0, 1.0}) e->add_information_upper(v);
  }
  return m;
}

}  // namespace csslam

#endif  // CSSLAM_NET_TEST_TEST_MESSAGES_H_
