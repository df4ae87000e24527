// A DDS writer that bypasses ttvla's validation, as a buggy or foreign participant would: tests
// use it to send invalid samples to readers and services and check they are rejected and counted.
#pragma once

#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/publisher/qos/PublisherQos.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <gtest/gtest.h>
#include <ttvla/msg/ttvlaPubSubTypes.h>

#include <chrono>
#include <string>
#include <thread>

#include "ttvla/dds/network.h"
#include "ttvla/dds/participant.h"
#include "ttvla/dds/topics.h"

namespace ttvla::testing {

template <typename Msg, typename PubSubType>
class RawWriter {
 public:
  RawWriter(uint32_t domain, const std::string& partition, const char* topic_name, const char* writer_profile) {
    namespace fdds = eprosima::fastdds::dds;
    using eprosima::fastrtps::types::ReturnCode_t;
    dds::load_profiles();
    auto* factory = fdds::DomainParticipantFactory::get_instance();
    fdds::DomainParticipantQos pqos;
    EXPECT_EQ(factory->get_participant_qos_from_profile(dds::profile::kParticipant, pqos), ReturnCode_t::RETCODE_OK);
    dds::configure_participant_qos("ttvla-raw-writer", pqos);  // the same network as the services'
    participant_ = factory->create_participant(domain, pqos);
    type_ = fdds::TypeSupport(new PubSubType());
    type_.register_type(participant_);
    fdds::PublisherQos pub_qos;
    if (!partition.empty()) pub_qos.partition().push_back(partition.c_str());
    auto* publisher = participant_->create_publisher(pub_qos);
    auto* topic = participant_->create_topic(topic_name, type_.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    fdds::DataWriterQos wqos;
    EXPECT_EQ(publisher->get_datawriter_qos_from_profile(writer_profile, wqos), ReturnCode_t::RETCODE_OK);
    writer_ = publisher->create_datawriter(topic, wqos);
  }
  ~RawWriter() {
    participant_->delete_contained_entities();
    eprosima::fastdds::dds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
  }
  bool write(Msg& sample) { return writer_->write(&sample); }
  // Matching is per side: samples written before *this* writer matched the reader are not sent.
  bool wait_for_matched(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    eprosima::fastdds::dds::PublicationMatchedStatus status;
    while (std::chrono::steady_clock::now() < deadline) {
      writer_->get_publication_matched_status(status);
      if (status.current_count > 0) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }

 private:
  eprosima::fastdds::dds::DomainParticipant* participant_ = nullptr;
  eprosima::fastdds::dds::TypeSupport type_;
  eprosima::fastdds::dds::DataWriter* writer_ = nullptr;
};

}  // namespace ttvla::testing
