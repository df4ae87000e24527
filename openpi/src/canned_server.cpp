// The canned openpi server: see canned_server.h. websocketpp's server on its own I/O thread.
#include "ttvla/openpi/canned_server.h"

#include <atomic>
#include <stdexcept>
#include <thread>
#include <websocketpp/config/asio_no_tls.hpp>
#include <websocketpp/server.hpp>

namespace ttvla::openpi {

// Reads of 1 MiB: a request (two 224x224 images, 300 KB) in one read instead of 19 of 16 KiB.
struct CannedConfig : websocketpp::config::asio {
  static const size_t connection_read_buffer_size = size_t{1} << 20;
};
using WsServer = websocketpp::server<CannedConfig>;

struct CannedServer::Impl {
  WsServer ws;
  std::thread io;
  std::vector<uint8_t> metadata, reply;
  std::atomic<uint64_t> requests{0};
  uint16_t port = 0;
};

CannedServer::CannedServer(std::vector<uint8_t> metadata, std::vector<uint8_t> reply) : impl_(std::make_unique<Impl>()) {
  Impl& s = *impl_;
  s.metadata = std::move(metadata);
  s.reply = std::move(reply);
  s.ws.clear_access_channels(websocketpp::log::alevel::all);
  s.ws.clear_error_channels(websocketpp::log::elevel::all);
  s.ws.init_asio();
  s.ws.set_reuse_addr(true);
  s.ws.set_socket_init_handler([](websocketpp::connection_hdl, websocketpp::lib::asio::ip::tcp::socket& socket) {
    websocketpp::lib::asio::error_code ec;
    socket.set_option(websocketpp::lib::asio::ip::tcp::no_delay(true), ec);
  });
  s.ws.set_open_handler([&s](websocketpp::connection_hdl h) {
    websocketpp::lib::error_code ec;
    s.ws.send(h, s.metadata.data(), s.metadata.size(), websocketpp::frame::opcode::binary, ec);
  });
  s.ws.set_message_handler([&s](websocketpp::connection_hdl h, WsServer::message_ptr) {
    websocketpp::lib::error_code ec;
    s.ws.send(h, s.reply.data(), s.reply.size(), websocketpp::frame::opcode::binary, ec);
    ++s.requests;
  });
  websocketpp::lib::error_code ec;
  s.ws.listen(websocketpp::lib::asio::ip::tcp::endpoint(websocketpp::lib::asio::ip::address_v4::loopback(), 0), ec);
  if (ec) throw std::runtime_error("canned policy server: cannot listen: " + ec.message());
  s.ws.start_accept(ec);
  if (ec) throw std::runtime_error("canned policy server: cannot accept: " + ec.message());
  websocketpp::lib::asio::error_code asio_ec;
  s.port = s.ws.get_local_endpoint(asio_ec).port();
  if (asio_ec) throw std::runtime_error("canned policy server: no local endpoint: " + asio_ec.message());
  s.io = std::thread([&s] { s.ws.run(); });
}

CannedServer::~CannedServer() {
  impl_->ws.stop();
  if (impl_->io.joinable()) impl_->io.join();
}

uint16_t CannedServer::port() const { return impl_->port; }
uint64_t CannedServer::requests() const { return impl_->requests; }

}  // namespace ttvla::openpi
