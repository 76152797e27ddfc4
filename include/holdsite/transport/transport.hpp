// The message transport behind a small interface, so that the controller, the simulated cell
// and the tests do not depend on LCM directly (after drake's DrakeLcmInterface).
//
// One implementation wraps LCM (make_lcm_transport): "memq://" inside one process (the
// default), "udpm://239.255.76.67:7667?ttl=0" between processes, "file:///x.lcmlog?mode=w" for
// logs. Messages are the generated holdsite/*.hpp types (lcmtypes/), encoded with LCM's wire
// format; publish<T>()/decode<T>() do the encoding.
//
// Not thread-safe: one thread publishes and handles. Handlers run inside handle().
#pragma once

#include <climits>
#include <cstddef>
#include <exception>
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace holdsite {

// Channel names (docs/messages.md).
namespace channel {
inline constexpr const char* kCamera[2] = {"HOLDSITE_CAMERA_A", "HOLDSITE_CAMERA_B"};
inline constexpr const char* kVision[2] = {"HOLDSITE_VISION_A", "HOLDSITE_VISION_B"};
// An external vision node's answers ([vision] source = "external"), per bin as kCamera.
inline constexpr const char* kExtVision[2] = {"HOLDSITE_EXT_VISION_A", "HOLDSITE_EXT_VISION_B"};
inline constexpr const char* kCameraRequest = "HOLDSITE_CAMERA_REQUEST";
inline constexpr const char* kCameraInfo = "HOLDSITE_CAMERA_INFO";
inline constexpr const char* kArmCommand = "HOLDSITE_ARM_COMMAND";
inline constexpr const char* kArmStatus = "HOLDSITE_ARM_STATUS";
inline constexpr const char* kGrasp = "HOLDSITE_GRASP";
inline constexpr const char* kSkip = "HOLDSITE_SKIP";
inline constexpr const char* kStats = "HOLDSITE_STATS";
inline constexpr const char* kClock = "HOLDSITE_CLOCK";
inline constexpr const char* kHeartbeat = "HOLDSITE_HEARTBEAT";
inline constexpr const char* kTruth = "HOLDSITE_TRUTH";
}  // namespace channel

inline constexpr const char* kDefaultLcmUrl = "memq://";
inline constexpr const char* kUdpLoopbackUrl = "udpm://239.255.76.67:7667?ttl=0";

class TransportError : public std::runtime_error {
 public:
  explicit TransportError(const std::string& what) : std::runtime_error(what) {}
};

class Transport {
 public:
  using Handler = std::function<void(const std::string& channel, const std::uint8_t* data, std::size_t size)>;
  virtual ~Transport() = default;

  virtual void publish_raw(const std::string& channel, const void* data, std::size_t size) = 0;
  // `channel` is a regular expression (LCM's), e.g. "HOLDSITE_.*". Handlers are called in
  // order of arrival. Returns a subscription id.
  virtual int subscribe_raw(const std::string& channel, Handler handler) = 0;
  // Delivers queued messages; waits at most timeout_ms for the first (0: do not wait).
  // Returns the number delivered. Throws TransportError when the provider fails (or, for a
  // log read with the file provider, at its end).
  virtual int handle(int timeout_ms) = 0;
  // Delivers at most one message (waiting at most timeout_ms); returns 1 or 0.
  virtual int handle_one(int timeout_ms) = 0;
  // Delivers until the queue is empty (timeout 0). Returns the number delivered.
  int drain() {
    int n = 0;
    for (int k; (k = handle(0)) > 0;) n += k;
    return n;
  }
  virtual const std::string& url() const = 0;

  template <typename Msg>
  void publish(const std::string& channel, const Msg& msg) {
    const int size = msg.getEncodedSize();
    buffer_.resize(static_cast<std::size_t>(size));
    if (msg.encode(buffer_.data(), 0, size) != size) throw TransportError("encoding a message for " + channel + " failed");
    publish_raw(channel, buffer_.data(), buffer_.size());
  }

 private:
  std::vector<std::uint8_t> buffer_;
};

// Encodes `msg` into bytes of its own (kept for repeats: the controller's round of commands, the
// cell's cache of served frames). Transport::publish encodes into a reused buffer instead.
template <typename Msg>
std::vector<std::uint8_t> encode(const Msg& msg) {
  std::vector<std::uint8_t> b(static_cast<std::size_t>(msg.getEncodedSize()));
  msg.encode(b.data(), 0, static_cast<int>(b.size()));
  return b;
}

// Decodes `data` as Msg; false if the bytes are not a Msg (wrong type hash or truncated).
// Generated decoders size an array from the message's own count before checking it against the
// buffer, so a damaged count throws (negative) out of a handler; that is a bad message, not a
// crash. (A huge positive count would allocate first: see Controller::on_image.)
template <typename Msg>
bool decode(const std::uint8_t* data, std::size_t size, Msg& out) {
  if (size > static_cast<std::size_t>(INT32_MAX)) return false;
  try {
    return out.decode(data, 0, static_cast<int>(size)) == static_cast<int>(size);
  } catch (const std::exception&) {
    return false;
  }
}

// An LCM transport for `url`. Throws TransportError naming the URL when LCM cannot be created
// (for udpm on a host with only loopback, the message says which route to add).
std::unique_ptr<Transport> make_lcm_transport(const std::string& url = kDefaultLcmUrl);

}  // namespace holdsite
