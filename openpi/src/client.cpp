// The websocket client of an openpi policy server: see client.h. websocketpp (asio, no TLS)
// runs its I/O on a thread of its own; calls wait on a condition variable, bounded.
#include "ttvla/openpi/client.h"

#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>
#include <websocketpp/client.hpp>
#include <websocketpp/config/asio_no_tls_client.hpp>

namespace ttvla::openpi {

using WsClient = websocketpp::client<websocketpp::config::asio_client>;

struct PolicyClient::Impl {
  Options options;
  WsClient ws;
  std::thread io;
  mutable std::mutex mutex;
  std::condition_variable changed;
  // State of the current connection; handlers of an older one (generation) are ignored.
  uint64_t generation = 0;
  websocketpp::connection_hdl handle;
  WsClient::connection_ptr pending;  // the current connection, opening or open
  bool open = false, closed = false;
  bool ready = false;  // open and its metadata frame read: requests may go
  std::string close_reason;
  std::string lost;  // why the last open connection ended, if the server ended it
  std::deque<std::pair<websocketpp::frame::opcode::value, std::string>> inbox;
  std::vector<uint8_t> metadata, reply;

  explicit Impl(Options o) : options(std::move(o)) {
    ws.clear_access_channels(websocketpp::log::alevel::all);
    ws.clear_error_channels(websocketpp::log::elevel::all);
    ws.init_asio();
    // Requests are one message each way: no Nagle delay on the small frames (asyncio servers,
    // openpi's among them, set TCP_NODELAY on their side too).
    ws.set_socket_init_handler([](websocketpp::connection_hdl, websocketpp::lib::asio::ip::tcp::socket& socket) {
      websocketpp::lib::asio::error_code ec;
      socket.set_option(websocketpp::lib::asio::ip::tcp::no_delay(true), ec);
    });
    ws.start_perpetual();
    io = std::thread([this] { ws.run(); });
  }
  ~Impl() {
    drop("client shut down");
    ws.stop_perpetual();
    ws.stop();
    if (io.joinable()) io.join();
  }

  // Ends the current connection, open or still opening: its handlers stop counting (a new
  // generation), so a handshake that completes late can never pass for a fresh connection.
  void drop(const std::string& why) {
    WsClient::connection_ptr con;
    bool was_open;
    {
      std::lock_guard<std::mutex> lock(mutex);
      ++generation;
      was_open = open;
      open = ready = false;
      closed = true;
      con = std::move(pending);
    }
    if (!con) return;
    if (was_open) {
      websocketpp::lib::error_code ec;
      ws.close(con->get_handle(), websocketpp::close::status::going_away, why, ec);  // best effort
    } else {
      ws.get_io_service().post([con] { con->terminate(websocketpp::lib::error_code()); });
    }
  }

  // Waits until `ready` or the deadline; false on timeout.
  template <typename Pred>
  bool wait(std::unique_lock<std::mutex>& lock, std::chrono::milliseconds timeout, Pred ready) {
    return changed.wait_for(lock, timeout, ready);
  }
};

PolicyClient::PolicyClient(Options options) : impl_(std::make_unique<Impl>(std::move(options))) {}
PolicyClient::~PolicyClient() = default;

void PolicyClient::connect() {
  Impl& s = *impl_;
  s.drop("reconnecting");
  websocketpp::lib::error_code ec;
  WsClient::connection_ptr con = s.ws.get_connection(s.options.uri, ec);
  if (ec) throw ServerError("policy server " + s.options.uri + ": " + ec.message());
  con->set_open_handshake_timeout(static_cast<long>(s.options.connect_timeout.count()));
  uint64_t gen;
  {
    std::lock_guard<std::mutex> lock(s.mutex);
    gen = ++s.generation;
    s.open = s.closed = s.ready = false;
    s.close_reason.clear();
    s.inbox.clear();
    s.pending = con;
  }
  con->set_open_handler([&s, gen](websocketpp::connection_hdl h) {
    std::lock_guard<std::mutex> lock(s.mutex);
    if (gen != s.generation) return;
    s.open = true;
    s.handle = h;
    s.changed.notify_all();
  });
  con->set_fail_handler([&s, gen](websocketpp::connection_hdl h) {
    std::lock_guard<std::mutex> lock(s.mutex);
    if (gen != s.generation) return;
    s.closed = true;
    const auto c = s.ws.get_con_from_hdl(h);
    // The transport's reason ("Connection refused") says more than websocketpp's own.
    s.close_reason = c->get_transport_ec() ? c->get_transport_ec().message() : c->get_ec().message();
    s.changed.notify_all();
  });
  con->set_close_handler([&s, gen](websocketpp::connection_hdl h) {
    std::lock_guard<std::mutex> lock(s.mutex);
    if (gen != s.generation) return;
    const auto c = s.ws.get_con_from_hdl(h);
    s.close_reason = "closed with code " + std::to_string(c->get_remote_close_code()) +
                     (c->get_remote_close_reason().empty() ? "" : " (" + c->get_remote_close_reason() + ")");
    if (s.open) s.lost = s.close_reason;
    s.open = s.ready = false;
    s.closed = true;
    s.changed.notify_all();
  });
  con->set_message_handler([&s, gen](websocketpp::connection_hdl, WsClient::message_ptr m) {
    std::lock_guard<std::mutex> lock(s.mutex);
    if (gen != s.generation) return;
    s.inbox.emplace_back(m->get_opcode(), std::move(m->get_raw_payload()));
    s.changed.notify_all();
  });
  s.ws.connect(con);
  std::unique_lock<std::mutex> lock(s.mutex);
  // The metadata frame completes the connection.
  const bool answered = s.wait(lock, s.options.connect_timeout, [&] { return !s.inbox.empty() || s.closed; });
  if (!answered || s.inbox.empty()) {
    const std::string why = !answered ? "no metadata frame within " + std::to_string(s.options.connect_timeout.count()) + " ms"
                                      : s.close_reason;
    const std::string lost = s.lost.empty() ? "" : "connection lost (" + s.lost + "), ";
    lock.unlock();
    s.drop("no metadata");
    throw ServerError("policy server " + s.options.uri + ": " + lost + "cannot connect: " + why);
  }
  auto [opcode, payload] = std::move(s.inbox.front());
  s.inbox.pop_front();
  if (opcode != websocketpp::frame::opcode::binary) {
    lock.unlock();
    s.drop("bad metadata");
    throw ServerError("policy server " + s.options.uri + ": its first frame is text, not the metadata: " + payload.substr(0, 200));
  }
  s.metadata.assign(payload.begin(), payload.end());
  s.lost.clear();
  s.ready = true;
}

bool PolicyClient::connected() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->ready;
}

void PolicyClient::disconnect() { impl_->drop("client disconnect"); }

const std::vector<uint8_t>& PolicyClient::call(const std::vector<uint8_t>& request) {
  Impl& s = *impl_;
  websocketpp::connection_hdl h;
  {
    std::lock_guard<std::mutex> lock(s.mutex);
    if (!s.ready) throw ServerError("policy server " + s.options.uri + ": not connected");
    s.inbox.clear();
    h = s.handle;
  }
  websocketpp::lib::error_code ec;
  s.ws.send(h, request.data(), request.size(), websocketpp::frame::opcode::binary, ec);
  if (ec) {
    s.drop("send failed");
    throw ServerError("policy server " + s.options.uri + ": send failed: " + ec.message());
  }
  std::unique_lock<std::mutex> lock(s.mutex);
  const bool answered = s.wait(lock, s.options.call_timeout, [&] { return !s.inbox.empty() || s.closed; });
  if (!answered) {
    lock.unlock();
    s.drop("reply timed out");
    throw ServerError("policy server " + s.options.uri + ": no reply within " +
                      std::to_string(s.options.call_timeout.count()) + " ms");
  }
  if (s.inbox.empty()) {
    const std::string why = s.close_reason;
    lock.unlock();
    s.drop("closed");
    throw ServerError("policy server " + s.options.uri + ": connection lost: " + why);
  }
  auto [opcode, payload] = std::move(s.inbox.front());
  s.inbox.pop_front();
  if (opcode != websocketpp::frame::opcode::binary) {
    // openpi's error path: the traceback as text, then a close.
    lock.unlock();
    s.drop("server error");
    std::string last_line = payload;
    while (!last_line.empty() && (last_line.back() == '\n' || last_line.back() == ' ')) last_line.pop_back();
    if (const size_t nl = last_line.rfind('\n'); nl != std::string::npos) last_line = last_line.substr(nl + 1);
    throw ServerError("policy server " + s.options.uri + " failed: " + last_line.substr(0, 200));
  }
  s.reply.assign(payload.begin(), payload.end());
  return s.reply;
}

const std::vector<uint8_t>& PolicyClient::metadata() const { return impl_->metadata; }
const PolicyClient::Options& PolicyClient::options() const { return impl_->options; }

}  // namespace ttvla::openpi
