// PolicyClient against the canned server: the metadata first, one reply per request, and a
// server that goes away is a ServerError naming what happened.
#include <gtest/gtest.h>

#include <memory>

#include "ttvla/openpi/canned_server.h"
#include "ttvla/openpi/client.h"

using namespace ttvla::openpi;

TEST(OpenpiClient, ReadsTheMetadataThenOneReplyPerRequest) {
  CannedServer server({0x81, 0xa1, 'k', 0x01}, {0x80});
  PolicyClient client({.uri = "ws://127.0.0.1:" + std::to_string(server.port())});
  EXPECT_FALSE(client.connected());
  client.connect();
  EXPECT_TRUE(client.connected());
  EXPECT_EQ(client.metadata(), (std::vector<uint8_t>{0x81, 0xa1, 'k', 0x01}));
  for (int i = 0; i < 3; ++i) EXPECT_EQ(client.call({1, 2, 3}), std::vector<uint8_t>{0x80});
  EXPECT_EQ(server.requests(), 3u);
}

TEST(OpenpiClient, AServerThatIsGoneIsAServerErrorAndTheClientIsDisconnected) {
  auto server = std::make_unique<CannedServer>(std::vector<uint8_t>{0x80}, std::vector<uint8_t>{0x80});
  const std::string uri = "ws://127.0.0.1:" + std::to_string(server->port());
  PolicyClient client({.uri = uri, .connect_timeout = std::chrono::milliseconds(1000),
                       .call_timeout = std::chrono::milliseconds(1000)});
  client.connect();
  server.reset();
  EXPECT_THROW(client.call({1}), ServerError);
  EXPECT_FALSE(client.connected());
  try {
    client.connect();
    FAIL() << "connected to a server that is gone";
  } catch (const ServerError& e) {
    EXPECT_NE(std::string(e.what()).find("policy server " + uri), std::string::npos) << e.what();
  }
}
