#include "ws_client.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

namespace vlic::cli {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

Url parse_url(const std::string& url) {
  const std::string scheme = "ws://";
  if (url.rfind(scheme, 0) != 0) throw std::invalid_argument("--url must start with ws://");
  const std::string rest = url.substr(scheme.size());
  const auto slash = rest.find('/');
  const std::string hostport = rest.substr(0, slash);
  Url u;
  u.path = slash == std::string::npos ? "/ws" : rest.substr(slash);
  const auto colon = hostport.rfind(':');
  u.host = colon == std::string::npos ? hostport : hostport.substr(0, colon);
  u.port = colon == std::string::npos ? "80" : hostport.substr(colon + 1);
  if (u.host.empty()) throw std::invalid_argument("--url has no host");
  return u;
}

struct WsClient::Impl {
  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  std::chrono::milliseconds timeout;
  beast::flat_buffer buffer;
  std::size_t last_frame_bytes = 0;

  // Runs the I/O context until `done` or the deadline; the stream's timer enforces it.
  template <class Op>
  void run(Op&& start, const char* what) {
    beast::error_code result = net::error::would_block;
    beast::get_lowest_layer(ws).expires_after(timeout);
    start([&](beast::error_code ec, auto&&...) { result = ec; });
    ioc.restart();
    ioc.run();
    if (result) {
      if (result == beast::error::timeout) throw ConnectError(std::string(what) + ": timed out");
      throw ConnectError(std::string(what) + ": " + result.message());
    }
  }

  // Reads one message; returns true for binary.
  bool read() {
    buffer.consume(buffer.size());
    run([&](auto h) { ws.async_read(buffer, h); }, "read");
    return ws.got_binary();
  }

  void write_text(const std::string& s) {
    ws.text(true);
    run([&](auto h) { ws.async_write(net::buffer(s), h); }, "write");
  }
};

WsClient::WsClient(const Url& url, std::chrono::milliseconds timeout) : impl_(std::make_unique<Impl>()) {
  impl_->timeout = timeout;
  tcp::resolver resolver(impl_->ioc);
  beast::error_code ec;
  const auto results = resolver.resolve(url.host, url.port, ec);
  if (ec) throw ConnectError("resolve " + url.host + ":" + url.port + ": " + ec.message());
  impl_->run([&](auto h) { beast::get_lowest_layer(impl_->ws).async_connect(results, h); },
             ("connect to " + url.host + ":" + url.port).c_str());
  // Requests are small messages: send each at once rather than let Nagle's algorithm
  // wait for an ACK of the one before (the server sets the same on its side).
  beast::error_code nodelay_ec;  // a failure only costs latency
  beast::get_lowest_layer(impl_->ws).socket().set_option(tcp::no_delay(true), nodelay_ec);
  impl_->ws.read_message_max(256ull << 20);  // frames up to 256 MiB
  impl_->run([&](auto h) { impl_->ws.async_handshake(url.host + ":" + url.port, url.path, h); }, "WebSocket handshake");
}

WsClient::~WsClient() = default;

protocol::Reply WsClient::call(const protocol::Request& req,
                               const std::function<void(const protocol::Progress&)>& on_progress) {
  impl_->write_text(protocol::encode_request(req));
  for (;;) {
    if (impl_->read()) continue;  // a frame of an earlier request: not ours
    const std::string text = beast::buffers_to_string(impl_->buffer.data());
    auto r = protocol::decode_reply(text);
    if (auto* e = std::get_if<protocol::DecodeError>(&r)) {
      throw ProtocolViolation("unreadable reply: " + e->message);
    }
    auto& rep = std::get<protocol::Reply>(r);
    if (rep.id && *rep.id != req.id) continue;
    if (auto* err = std::get_if<protocol::ErrorReply>(&rep.body)) throw ServerError(err->code, err->message);
    if (const auto* p = std::get_if<protocol::Progress>(&rep.body)) {
      if (on_progress) on_progress(*p);
      continue;  // the reply follows
    }
    return rep;
  }
}

std::vector<std::uint8_t> WsClient::render(const protocol::Request& req, protocol::FrameHeader& header) {
  impl_->write_text(protocol::encode_request(req));
  for (;;) {
    if (impl_->read()) {
      const auto data = impl_->buffer.data();
      const std::span<const std::uint8_t> bytes(static_cast<const std::uint8_t*>(data.data()), data.size());
      protocol::Limits lim;
      auto f = protocol::decode_frame(bytes, lim);
      if (auto* e = std::get_if<protocol::DecodeError>(&f)) {
        throw ProtocolViolation("unreadable frame: " + e->message);
      }
      auto& frame = std::get<protocol::Frame>(f);
      if (frame.header.id != req.id) continue;
      header = frame.header;
      impl_->last_frame_bytes = bytes.size();
      return {frame.image.begin(), frame.image.end()};
    }
    const std::string text = beast::buffers_to_string(impl_->buffer.data());
    auto r = protocol::decode_reply(text);
    if (auto* e = std::get_if<protocol::DecodeError>(&r)) {
      throw ProtocolViolation("unreadable reply: " + e->message);
    }
    auto& rep = std::get<protocol::Reply>(r);
    if (rep.id && *rep.id != req.id) continue;
    if (auto* err = std::get_if<protocol::ErrorReply>(&rep.body)) throw ServerError(err->code, err->message);
    throw ProtocolViolation("expected a frame, got a text reply");
  }
}

std::size_t WsClient::last_frame_bytes() const {
  return impl_->last_frame_bytes;
}

void WsClient::close() {
  try {
    impl_->run([&](auto h) { impl_->ws.async_close(websocket::close_code::normal, h); }, "close");
  } catch (const ConnectError&) {
    // The server may already have closed; nothing is lost.
  }
}

}  // namespace vlic::cli
