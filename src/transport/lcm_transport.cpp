// Transport over LCM's C API (lcm/lcm.h): the thinnest wrapper that keeps handlers as
// std::function and turns provider failures into exceptions with an actionable message.
#include <lcm/lcm.h>

#include <cerrno>

#include <deque>

#include "holdsite/transport/transport.hpp"

namespace holdsite {
namespace {

class LcmTransport final : public Transport {
 public:
  explicit LcmTransport(const std::string& url) : url_(url) {
    lcm_ = lcm_create(url.c_str());
    if (!lcm_) {
      std::string msg = "--lcm-url " + url + ": could not create an LCM instance";
      if (url.rfind("udpm://", 0) == 0 || url.empty())
        msg += " (UDP multicast needs a route: on a host or network namespace with only loopback run, as root, "
               "`ip link set lo up && ip route add 224.0.0.0/4 dev lo`; or use memq:// in one process)";
      else if (url.rfind("file://", 0) == 0)
        msg += " (file provider: check the path and ?mode=r or ?mode=w)";
      else if (url.rfind("memq://", 0) != 0)
        msg += " (known providers: memq://, udpm://ADDR:PORT?ttl=0, file:///PATH?mode=r|w)";
      throw TransportError(msg);
    }
  }
  ~LcmTransport() override {
    for (auto* s : subs_) lcm_unsubscribe(lcm_, s);
    lcm_destroy(lcm_);
  }

  void publish_raw(const std::string& channel, const void* data, std::size_t size) override {
    if (lcm_publish(lcm_, channel.c_str(), data, static_cast<unsigned int>(size)) != 0)
      throw TransportError("--lcm-url " + url_ + ": publishing on " + channel + " failed");
  }

  int subscribe_raw(const std::string& channel, Handler handler) override {
    handlers_.push_back(std::move(handler));
    auto* ctx = &handlers_.back();
    lcm_subscription_t* s = lcm_subscribe(lcm_, channel.c_str(), &LcmTransport::on_message, ctx);
    if (!s) throw TransportError("--lcm-url " + url_ + ": subscribing to " + channel + " failed");
    subs_.push_back(s);
    return static_cast<int>(subs_.size()) - 1;
  }

  int handle(int timeout_ms) override {
    int n = 0;
    errno = 0;
    int rc = lcm_handle_timeout(lcm_, timeout_ms);
    while (rc > 0) {
      ++n;
      rc = lcm_handle_timeout(lcm_, 0);
    }
    if (rc < 0 && errno == EINTR) return n;  // a signal: the caller's loop decides
    if (rc < 0) {
      if (url_.rfind("file://", 0) == 0) throw TransportError("--lcm-url " + url_ + ": end of log (or read error)");
      throw TransportError("--lcm-url " + url_ + ": lcm_handle failed");
    }
    return n;
  }

  int handle_one(int timeout_ms) override {
    const int rc = lcm_handle_timeout(lcm_, timeout_ms);
    if (rc < 0 && errno == EINTR) return 0;
    if (rc < 0) throw TransportError("--lcm-url " + url_ + (url_.rfind("file://", 0) == 0 ? ": end of log (or read error)" : ": lcm_handle failed"));
    return rc > 0 ? 1 : 0;
  }

  const std::string& url() const override { return url_; }

 private:
  static void on_message(const lcm_recv_buf_t* rbuf, const char* channel, void* user) {
    auto* h = static_cast<Handler*>(user);
    (*h)(channel, static_cast<const std::uint8_t*>(rbuf->data), rbuf->data_size);
  }

  std::string url_;
  lcm_t* lcm_ = nullptr;
  std::deque<Handler> handlers_;  // deque: stable addresses for the LCM user pointers
  std::vector<lcm_subscription_t*> subs_;
};

}  // namespace

std::unique_ptr<Transport> make_lcm_transport(const std::string& url) { return std::make_unique<LcmTransport>(url); }

}  // namespace holdsite
